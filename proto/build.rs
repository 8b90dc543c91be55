//! Generates the gRPC code from `bodyschema/v1/*.proto` with the vendored protoc, so no
//! system protoc is needed.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = [
        "bodyschema/v1/common.proto",
        "bodyschema/v1/robot.proto",
        "bodyschema/v1/calibration.proto",
        "bodyschema/v1/hand.proto",
        "bodyschema/v1/reachability.proto",
        "bodyschema/v1/reach.proto",
        "bodyschema/v1/reaching.proto",
    ];
    for proto in protos {
        println!("cargo:rerun-if-changed={proto}");
    }
    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(protoc_bin_vendored::protoc_bin_path()?);
    // The descriptor set serves gRPC reflection (so grpcurl needs no .proto files).
    let descriptors = std::path::PathBuf::from(std::env::var("OUT_DIR")?).join("bodyschema_descriptor.bin");
    tonic_prost_build::configure().file_descriptor_set_path(descriptors).compile_with_config(
        config,
        &protos,
        &["."],
    )?;
    Ok(())
}
