//! mujoco-rs links libmujoco dynamically but sets no rpath. A package whose binaries, tests or
//! examples link it calls [`emit`] from its build script, so they run without
//! `LD_LIBRARY_PATH` from the library that `cargo xtask setup` unpacked (the repository's
//! `.cargo/config.toml` points `MUJOCO_DYNAMIC_LINK_DIR` at it).

/// Print the build-script lines that give this package's artefacts the rpath.
pub fn emit() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) => println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}"),
        Err(_) => println!(
            "cargo:warning=MUJOCO_DYNAMIC_LINK_DIR is not set: run `cargo xtask setup` (the .cargo/config.toml of the repository sets it)"
        ),
    }
}
