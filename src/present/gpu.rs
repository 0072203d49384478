//! GPU setup in one place: instance, adapter, device and queue, and the
//! surface configuration.
//!
//! Grey values must reach the screen as the PNG has them, so the surface
//! is configured with a non-sRGB (`*Unorm`) format: the shader's output is
//! stored unchanged. When a surface offers only sRGB formats, the surface
//! keeps its sRGB format and is drawn through a non-sRGB view of it, which
//! stores the same bytes ([`choose_format`]).

use wgpu::{
    Adapter, Device, Instance, InstanceDescriptor, Queue, Surface, SurfaceConfiguration,
    TextureFormat,
};

use super::PresentError;

/// An adapter with its device and queue.
#[derive(Debug, Clone)]
pub struct Gpu {
    /// The adapter (for its description and surface capabilities).
    pub adapter: Adapter,
    /// The device.
    pub device: Device,
    /// Its queue.
    pub queue: Queue,
}

impl Gpu {
    /// A GPU for offscreen rendering (tests, read-back), from the
    /// environment's backend choice (`WGPU_BACKEND`, default: Vulkan first).
    pub fn offscreen() -> Result<Gpu, PresentError> {
        let instance = Instance::new(InstanceDescriptor::new_without_display_handle_from_env());
        Gpu::request(&instance, None)
    }

    /// An adapter (able to present to `surface`, if given) and its device.
    pub fn request(
        instance: &Instance,
        surface: Option<&Surface<'_>>,
    ) -> Result<Gpu, PresentError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            compatible_surface: surface,
            ..Default::default()
        }))
        .map_err(|e| PresentError::NoAdapter(e.to_string()))?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("texsearch"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| PresentError::NoAdapter(format!("{}: {e}", adapter.get_info().name)))?;
        Ok(Gpu {
            adapter,
            device,
            queue,
        })
    }

    /// The adapter as the sidecar records it.
    #[must_use]
    pub fn describe(&self) -> serde_json::Value {
        let info = self.adapter.get_info();
        serde_json::json!({
            "name": info.name,
            "backend": format!("{:?}", info.backend),
            "device_type": format!("{:?}", info.device_type),
            "driver": info.driver,
            "driver_info": info.driver_info,
        })
    }
}

/// From a surface's formats, the one to configure it with and the format of
/// the view drawn into: the first 8-bit non-sRGB format, or else an 8-bit
/// sRGB one drawn through its non-sRGB view. `None` if neither is offered.
#[must_use]
pub fn choose_format(formats: &[TextureFormat]) -> Option<(TextureFormat, TextureFormat)> {
    const EIGHT_BIT: [TextureFormat; 2] = [TextureFormat::Bgra8Unorm, TextureFormat::Rgba8Unorm];
    if let Some(&f) = formats.iter().find(|f| EIGHT_BIT.contains(f)) {
        return Some((f, f));
    }
    formats
        .iter()
        .find(|f| EIGHT_BIT.contains(&f.remove_srgb_suffix()))
        .map(|&f| (f, f.remove_srgb_suffix()))
}

/// The configuration for a `width × height` surface: Fifo (frames paced by
/// the display), at most one frame queued so a frame is shown at the next
/// refresh after it is presented, and a non-sRGB format (see
/// [`choose_format`]). Returns it and the format to draw in.
pub fn surface_config(
    gpu: &Gpu,
    surface: &Surface<'_>,
    width: u32,
    height: u32,
) -> Result<(SurfaceConfiguration, TextureFormat), PresentError> {
    let caps = surface.get_capabilities(&gpu.adapter);
    let (format, view_format) = choose_format(&caps.formats).ok_or_else(|| {
        PresentError::NoAdapter(format!(
            "the surface offers no 8-bit RGBA format (it offers {:?})",
            caps.formats
        ))
    })?;
    let config = SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        format,
        color_space: wgpu::SurfaceColorSpace::default(),
        width: width.max(1),
        height: height.max(1),
        present_mode: wgpu::PresentMode::Fifo,
        desired_maximum_frame_latency: 1,
        alpha_mode: caps
            .alpha_modes
            .first()
            .copied()
            .unwrap_or(wgpu::CompositeAlphaMode::Auto),
        view_formats: if view_format == format {
            vec![]
        } else {
            vec![view_format]
        },
    };
    Ok((config, view_format))
}

#[cfg(test)]
mod tests {
    use super::*;
    use TextureFormat::*;

    #[test]
    fn a_non_srgb_format_is_preferred() {
        assert_eq!(
            choose_format(&[Bgra8UnormSrgb, Bgra8Unorm]),
            Some((Bgra8Unorm, Bgra8Unorm))
        );
        assert_eq!(
            choose_format(&[Rgba16Float, Rgba8UnormSrgb, Rgba8Unorm]),
            Some((Rgba8Unorm, Rgba8Unorm))
        );
    }

    #[test]
    fn an_srgb_only_surface_is_drawn_through_a_non_srgb_view() {
        assert_eq!(
            choose_format(&[Bgra8UnormSrgb]),
            Some((Bgra8UnormSrgb, Bgra8Unorm))
        );
        assert_eq!(choose_format(&[Rgba16Float]), None);
    }
}
