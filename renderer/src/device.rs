//! Choosing the adapter and opening the device: headless, hardware first, software
//! (lavapipe on Vulkan, llvmpipe on GL) as the fallback, or forced by `BODYSCHEMA_ADAPTER`.

use crate::RenderError;

/// Which kind of adapter to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A hardware GPU when there is one, else a software rasteriser.
    Auto,
    /// A hardware GPU only.
    Hardware,
    /// A software rasteriser only (lavapipe or llvmpipe).
    Software,
}

impl AdapterChoice {
    /// From `BODYSCHEMA_ADAPTER` (auto, hardware or software); `Auto` when unset.
    pub fn from_env() -> Result<AdapterChoice, RenderError> {
        match std::env::var("BODYSCHEMA_ADAPTER") {
            Err(_) => Ok(AdapterChoice::Auto),
            Ok(value) => value.parse(),
        }
    }
}

impl std::str::FromStr for AdapterChoice {
    type Err = RenderError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "" | "auto" => Ok(AdapterChoice::Auto),
            "hardware" | "gpu" => Ok(AdapterChoice::Hardware),
            "software" | "cpu" => Ok(AdapterChoice::Software),
            _ => Err(RenderError::BadAdapterChoice(s.to_owned())),
        }
    }
}

/// What the adapter is, for logs, benchmark JSON and the service's info call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterReport {
    /// The adapter's name as the driver reports it.
    pub name: String,
    /// The graphics API in lower case (`vulkan`, `gl`).
    pub backend: String,
    /// The kind of device in lower case (`discretegpu`, `integratedgpu`, `cpu`, ...).
    pub device_type: String,
}

impl AdapterReport {
    /// A software rasteriser (lavapipe, llvmpipe, SwiftShader): the CPU's cores do its work.
    pub fn is_software(&self) -> bool {
        self.device_type == "cpu" || SOFTWARE_NAMES.iter().any(|s| self.name.to_lowercase().contains(s))
    }
}

const SOFTWARE_NAMES: [&str; 4] = ["llvmpipe", "lavapipe", "swiftshader", "softpipe"];

impl std::fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.backend, self.device_type)
    }
}

/// An open device and its queue.
#[derive(Debug)]
pub struct Gpu {
    /// The open device.
    pub device: wgpu::Device,
    /// The device's queue.
    pub queue: wgpu::Queue,
    /// The adapter's limits, all requested for the device.
    pub limits: wgpu::Limits,
    /// What the adapter is.
    pub report: AdapterReport,
}

fn is_software(info: &wgpu::AdapterInfo) -> bool {
    info.device_type == wgpu::DeviceType::Cpu || SOFTWARE_NAMES.iter().any(|s| info.name.to_lowercase().contains(s))
}

/// Hardware adapters first (discrete before integrated), then software; Vulkan before GL.
fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let kind = match info.device_type {
        _ if is_software(info) => 3,
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        _ => 2,
    };
    let backend = if info.backend == wgpu::Backend::Vulkan { 0 } else { 1 };
    (kind, backend)
}

fn allowed(choice: AdapterChoice, info: &wgpu::AdapterInfo) -> bool {
    match choice {
        AdapterChoice::Auto => true,
        AdapterChoice::Hardware => !is_software(info),
        AdapterChoice::Software => is_software(info),
    }
}

fn adapters_of(backends: wgpu::Backends) -> Vec<wgpu::Adapter> {
    let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
    descriptor.backends = backends;
    pollster::block_on(wgpu::Instance::new(descriptor).enumerate_adapters(backends))
}

impl Gpu {
    /// Opens the best adapter allowed by `choice`.
    pub fn new(choice: AdapterChoice) -> Result<Gpu, RenderError> {
        // Vulkan first; GL (llvmpipe through EGL) only where Vulkan has nothing to offer,
        // since probing EGL on a headless machine only adds noise.
        let mut adapters = adapters_of(wgpu::Backends::VULKAN);
        if adapters.iter().all(|a| !allowed(choice, &a.get_info())) {
            adapters.extend(adapters_of(wgpu::Backends::GL));
        }
        let found: Vec<String> =
            adapters.iter().map(|a| a.get_info()).map(|i| format!("{} ({:?})", i.name, i.backend)).collect();
        adapters.retain(|a| allowed(choice, &a.get_info()));
        adapters.sort_by_key(|a| rank(&a.get_info()));
        let adapter = adapters.into_iter().next().ok_or_else(|| RenderError::NoAdapter {
            wanted: match choice {
                AdapterChoice::Auto => "usable",
                AdapterChoice::Hardware => "hardware",
                AdapterChoice::Software => "software",
            },
            found: if found.is_empty() { "none at all".into() } else { format!("only {}", found.join(", ")) },
        })?;
        let info = adapter.get_info();
        let report = AdapterReport {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend).to_lowercase(),
            device_type: format!("{:?}", info.device_type).to_lowercase(),
        };
        // Ask for the adapter's own limits: the atlas and pose buffers are sized from them.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("bodyschema"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        tracing::info!("graphics adapter: {report}");
        Ok(Gpu { device, queue, limits, report })
    }
}
