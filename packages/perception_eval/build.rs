//! mujoco-rs links libmujoco dynamically but sets no rpath: give this package's binaries,
//! tests and examples one to the library that `cargo xtask setup` unpacked.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) => println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}"),
        Err(_) => println!(
            "cargo:warning=MUJOCO_DYNAMIC_LINK_DIR is not set: run `cargo xtask setup` (the .cargo/config.toml of the repository sets it)"
        ),
    }
}
