//! Builds the OMPL shim when the `ompl` feature is on. Include paths come from pkg-config
//! (`ompl`, `eigen3`) with Debian's paths as the fallback; `ompl` is linked directly because
//! Debian's `ompl.pc` names Boost libraries that do not exist.

fn main() {
    #[cfg(feature = "ompl")]
    ompl();
}

#[cfg(feature = "ompl")]
fn ompl() {
    let mut includes: Vec<String> = Vec::new();
    for pkg in ["ompl", "eigen3"] {
        match std::process::Command::new("pkg-config")
            .args(["--cflags-only-I", pkg])
            .output()
        {
            Ok(out) if out.status.success() => {
                for flag in String::from_utf8_lossy(&out.stdout).split_whitespace() {
                    if let Some(p) = flag.strip_prefix("-I") {
                        includes.push(p.to_owned());
                    }
                }
            }
            _ => {}
        }
    }
    for fallback in ["/usr/include/ompl-1.5", "/usr/include/eigen3"] {
        if !includes.iter().any(|p| p == fallback) && std::path::Path::new(fallback).exists() {
            includes.push(fallback.to_owned());
        }
    }
    if !includes
        .iter()
        .any(|p| std::path::Path::new(p).join("ompl/base/Planner.h").exists())
    {
        eprintln!(
            "error: hct-ffi feature `ompl`: OMPL headers not found (looked in {includes:?}); \
             install Debian's libompl-dev (apt-get install libompl-dev)"
        );
        std::process::exit(1);
    }
    let mut b = cxx_build::bridge("src/ompl.rs");
    b.file("cpp/ompl_shim.cpp")
        .std("c++17")
        .flag_if_supported("-w");
    for p in &includes {
        b.include(p);
    }
    b.compile("hct_ompl_shim");
    println!("cargo:rustc-link-lib=ompl");
    println!("cargo:rerun-if-changed=cpp/ompl_shim.cpp");
    println!("cargo:rerun-if-changed=cpp/ompl_shim.h");
    println!("cargo:rerun-if-changed=src/ompl.rs");
}
