//! `bodyschema render`: what the renderer sees, as PNG files people can look at.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_model::PartSet;
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions, ViewImages};

use crate::png_out::{write_gray, write_rgb};
use crate::robot_args::{ConfigurationArgs, RobotArgs};

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    #[command(flatten)]
    robot: RobotArgs,
    #[command(flatten)]
    configuration: ConfigurationArgs,
    /// Render these links and everything below them (repeatable) [default: the first
    /// arm's render_from]
    #[arg(long = "links-from", value_name = "LINK")]
    links_from: Vec<String>,
    /// Images to write, comma-separated: shaded, silhouette, edges, depth, ids
    #[arg(long, value_delimiter = ',', default_values_t = ["shaded".to_owned(), "silhouette".to_owned(), "edges".to_owned(), "depth".to_owned(), "ids".to_owned()])]
    kinds: Vec<String>,
    /// Output folder (made if missing)
    #[arg(long, default_value = "render")]
    out: PathBuf,
}

const KINDS: [&str; 5] = ["shaded", "silhouette", "edges", "depth", "ids"];

pub(super) fn run(args: RenderArgs) -> Result<()> {
    if let Some(bad) = args.kinds.iter().find(|k| !KINDS.contains(&k.as_str())) {
        bail!("--kinds: '{bad}' is not one of {}", KINDS.join(", "));
    }
    let loaded = args.robot.load(true)?;
    let q = args.configuration.positions(&loaded)?;
    let cameras = &loaded.profile.cameras;
    if cameras.is_empty() {
        bail!("the robot has no cameras: give a profile with [[cameras]] or --camera NAME=LINK@x,y,z,r,p,y");
    }
    let links_from = if args.links_from.is_empty() {
        loaded.profile.arm("").context("--links-from (the profile has no arm to render)")?.render_from.clone()
    } else {
        args.links_from.clone()
    };
    let parts = PartSet::below(&loaded.robot, cameras, &links_from)?;
    if parts.meshes.is_empty() {
        bail!("no link at or below {} has a mesh", links_from.join(", "));
    }
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
    let mut renderer = BatchRenderer::new(gpu, &parts.meshes, &intrinsics, RendererOptions::default())?;
    let mut poses = Vec::new();
    parts.push_hypothesis(&q, &mut poses)?;
    let images = renderer.render_images(&poses, true)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    println!("{} parts, {} triangles, on {}", parts.meshes.len(), renderer.triangles(), renderer.adapter());
    for (camera, view) in cameras.iter().zip(&images) {
        for kind in &args.kinds {
            let path = args.out.join(format!("{}-{kind}.png", camera.name));
            write_kind(&path, kind, view)?;
            println!("  {}", path.display());
        }
        println!("  {}: {} edge pixels", camera.name, view.edge_count());
    }
    Ok(())
}

fn write_kind(path: &std::path::Path, kind: &str, view: &ViewImages) -> Result<()> {
    let (w, h) = (view.width, view.height);
    match kind {
        "shaded" => write_gray(path, w, h, view.shaded()),
        "silhouette" => write_gray(path, w, h, &view.silhouette()),
        "edges" => write_gray(path, w, h, &view.edges()),
        "depth" => {
            // Near is bright; the visible range is stretched over 8 bits.
            let depth = view.depth_m();
            let covered = depth.iter().copied().filter(|&d| d > 0.0);
            let (near, far) = covered.fold((f32::MAX, 0.0f32), |(lo, hi), d| (lo.min(d), hi.max(d)));
            let span = (far - near).max(1e-6);
            let pixels: Vec<u8> =
                depth.iter().map(|&d| if d > 0.0 { (255.0 - 200.0 * (d - near) / span) as u8 } else { 0 }).collect();
            write_gray(path, w, h, &pixels)
        }
        _ => {
            let pixels: Vec<u8> = view.part_ids().iter().flat_map(|&id| palette(id)).collect();
            write_rgb(path, w, h, &pixels)
        }
    }
}

/// A distinct colour per part id (0, the background, is black).
fn palette(id: u16) -> [u8; 3] {
    if id == 0 {
        return [0, 0, 0];
    }
    let hue = (id as f32 * 0.618_034).fract() * 6.0;
    let x = 1.0 - (hue % 2.0 - 1.0).abs();
    let (r, g, b) = match hue as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}
