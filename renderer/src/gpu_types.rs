//! The structs shared with `shaders.wgsl`, laid out as WGSL lays them out; a test holds
//! every field's offset and every struct's size against the shader's own declarations.

/// A camera as the vertex shader projects with it (WGSL `Camera`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct GpuCamera {
    pub(crate) fx: f32,
    pub(crate) fy: f32,
    pub(crate) cx: f32,
    pub(crate) cy: f32,
    pub(crate) width: f32,
    pub(crate) height: f32,
    pub(crate) near: f32,
    pub(crate) far: f32,
}

/// How the vertex shader indexes the poses (WGSL `RasterParams`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct RasterParams {
    pub(crate) parts: u32,
    pub(crate) cameras: u32,
    /// The submission's tag in every packed pixel (host scoring; 0 otherwise).
    pub(crate) tag: u32,
    pub(crate) _pad1: u32,
}

/// How the scoring shader reads the tiles (WGSL `ScoreParams`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct ScoreParams {
    pub(crate) tile_width: u32,
    pub(crate) tile_height: u32,
    /// vec4s of pixels per row and per tile of the packed buffer.
    pub(crate) row_pitch: u32,
    pub(crate) tile_stride: u32,
    pub(crate) cameras: u32,
    pub(crate) depth_jump: u32,
    pub(crate) margin: u32,
    pub(crate) _pad0: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Vertex;

    /// Each member's name and byte offset, and the struct's size, as naga lays out the
    /// shader's struct `name`.
    fn wgsl_layout(name: &str) -> (Vec<(String, u32)>, u32) {
        let module = naga::front::wgsl::parse_str(include_str!("shaders.wgsl")).expect("the shader parses");
        let ty = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).expect("the struct is declared");
        let naga::TypeInner::Struct { members, span } = &ty.1.inner else { panic!("{name} is not a struct") };
        (members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect(), *span)
    }

    macro_rules! assert_matches_wgsl {
        ($rust:ty, $wgsl:literal, [$($field:ident),*]) => {{
            let (members, size) = wgsl_layout($wgsl);
            let rust: Vec<(String, u32)> =
                vec![$((stringify!($field).to_owned(), std::mem::offset_of!($rust, $field) as u32)),*];
            assert_eq!(rust, members, "{} and the shader's {} have the same fields at the same offsets", stringify!($rust), $wgsl);
            assert_eq!(std::mem::size_of::<$rust>() as u32, size, "{} is as large as the shader's {}", stringify!($rust), $wgsl);
        }};
    }

    #[test]
    fn every_struct_shared_with_the_shader_has_the_shaders_layout() {
        assert_matches_wgsl!(GpuCamera, "Camera", [fx, fy, cx, cy, width, height, near, far]);
        assert_matches_wgsl!(RasterParams, "RasterParams", [parts, cameras, tag, _pad1]);
        assert_matches_wgsl!(
            ScoreParams,
            "ScoreParams",
            [tile_width, tile_height, row_pitch, tile_stride, cameras, depth_jump, margin, _pad0]
        );
        // The vertex buffer: vs_main's inputs at locations 0 (position) and 1 (part).
        assert_eq!(std::mem::offset_of!(Vertex, part), 12);
        assert_eq!(std::mem::size_of::<Vertex>(), 16);
    }
}
