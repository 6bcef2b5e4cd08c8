//! Compiles the protobuf API with protox (pure Rust; no protoc needed) and
//! keeps the descriptor set for gRPC server reflection.

use protox::prost::Message;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "proto/gaitq/v1/gaitq.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["proto"])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("gaitq_descriptor.bin"), fds.encode_to_vec())?;
    // Our codec decodes each message from one slice (see src/grpc/api/codec.rs).
    tonic_prost_build::configure()
        .codec_path("crate::grpc::api::codec::SliceCodec")
        // A stream's answers move through several layers each; the summary,
        // sent once, would make every one of them 470 bytes instead of 120.
        .boxed(".gaitq.v1.JointAnglesResponse.msg.summary")
        .compile_fds(fds)?;
    Ok(())
}
