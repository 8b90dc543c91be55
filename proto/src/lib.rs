//! The `bodyschema.v1` gRPC protocol: messages and service stubs generated from the
//! `.proto` files in this crate. No logic lives here.

#[allow(unreachable_pub, missing_debug_implementations, clippy::all)]
pub mod v1 {
    tonic::include_proto!("bodyschema.v1");

    /// The encoded descriptors of every `bodyschema.v1` file, for gRPC reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("bodyschema_descriptor");
}

#[cfg(test)]
mod tests {
    use prost::Message;

    use super::v1::{JointDescription, RobotDescription};

    #[test]
    fn continuous_joints_leave_their_limits_absent_on_the_wire() {
        let description = RobotDescription {
            name: "icub-like".into(),
            joints: vec![JointDescription { name: "wrist".into(), r#type: "continuous".into(), ..Default::default() }],
            ..Default::default()
        };
        let decoded = RobotDescription::decode(description.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(decoded, description);
        assert_eq!(decoded.joints[0].lower_deg, None);
    }
}
