//! GPU → CPU readback: map a buffer, wait for the device, copy the bytes out. The mapped
//! range is never assumed aligned for the target type.

use crate::RenderError;

/// Row pitch of a texture copy: `row_bytes` rounded up to wgpu's copy alignment.
pub(crate) fn padded_row_bytes(row_bytes: u32) -> u32 {
    row_bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// The first `size` bytes of a `MAP_READ` buffer whose copy has been submitted, as `T`s.
pub(crate) fn read_buffer<T: bytemuck::Pod>(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    size: u64,
) -> Result<Vec<T>, RenderError> {
    let slice = buffer.slice(..size);
    map_for_reading(device, &slice, None)?;
    let values = {
        let view = slice.get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        bytemuck::pod_collect_to_vec(&view)
    };
    buffer.unmap();
    Ok(values)
}

/// Maps `slice` of a `MAP_READ` buffer whose copy has been submitted, waiting for the
/// device: for submission `index` (later ones may go on), or for everything submitted.
pub(crate) fn map_for_reading(
    device: &wgpu::Device,
    slice: &wgpu::BufferSlice<'_>,
    index: Option<wgpu::SubmissionIndex>,
) -> Result<(), RenderError> {
    let (sender, receiver) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |result| {
        let _ = sender.send(result);
    });
    device
        .poll(wgpu::PollType::Wait { submission_index: index, timeout: None })
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    receiver.recv().map_err(|e| RenderError::Readback(e.to_string()))?.map_err(|e| RenderError::Readback(e.to_string()))
}
