//! Generates the Rust types of the `.proto` files with prost. The `.proto` files are
//! parsed by protox (pure Rust), so no system `protoc` is needed; the compiled
//! `FileDescriptorSet` is written beside them.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["proto/aim/v1/aim.proto"];
    for p in protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let descriptors = protox::compile(protos, ["proto"])?;
    // The descriptor set travels with recordings (MCAP schemas), so a reader
    // decodes `aim.v1` messages without the `.proto` files.
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out.join("aim.v1.fds.bin"),
        prost::Message::encode_to_vec(&descriptors),
    )?;
    prost_build::Config::new().compile_fds(descriptors)?;
    Ok(())
}
