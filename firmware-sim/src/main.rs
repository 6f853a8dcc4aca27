//! `weldstereo-sim`: placeholder. The cycle-budget simulator arrives with its own issue; for now it
//! reports the working memory of the default configuration, which is real and exact.

use weldstereo_core::StereoConfig;

fn main() {
    let cfg = StereoConfig::new(640, 64);
    match cfg.working_memory_bytes() {
        Ok(bytes) => println!("default 640 px x 64 disparities: {bytes} bytes of working memory"),
        Err(e) => {
            eprintln!("weldstereo-sim: {e}");
            std::process::exit(2);
        }
    }
}
