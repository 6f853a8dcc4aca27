//! Workspace root package: owns the integration tests in `tests/` and benches in `benches/`.
