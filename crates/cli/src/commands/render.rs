//! `placelearn render`.

use super::{load_world, read_grid};
use crate::args::{GridRenderArgs, PlanArgs, RenderCommand};
use crate::config::strategy;
use crate::draw::grid::{render_grid, GridStyle};
use crate::draw::plan::render_world;
use crate::fsio::{check_parent, write_atomic};
use anyhow::{Context, Result};
use sonar_sim::{case_poses, SimConfig};

pub fn run(cmd: RenderCommand) -> Result<()> {
    match cmd {
        RenderCommand::Plan(a) => plan(a),
        RenderCommand::Grid(a) => grid(a),
    }
}

fn grid(a: GridRenderArgs) -> Result<()> {
    check_parent(&a.out)?;
    anyhow::ensure!(
        (1..=64).contains(&a.scale),
        "--scale must be 1 to 64 pixels per cell, found {}",
        a.scale
    );
    let (grid, _) = read_grid(&a.grid)?;
    // 3 bytes a pixel in the picture, about as much again to encode it.
    let (w, h) = (grid.cols() as u64 * u64::from(a.scale), grid.rows() as u64 * u64::from(a.scale));
    let max = sensorlog::map_server::max_pixels();
    anyhow::ensure!(
        w * h <= max,
        "rendering {} at --scale {} makes a {w} x {h} picture, over the limit of {max} pixels \
         (a smaller --scale, or PLACELEARN_MAX_PIXELS)",
        a.grid.display(),
        a.scale
    );
    let (lo, hi) = placelib::LPS_THRESHOLDS;
    let style = if a.ternary { GridStyle::Ternary { lo, hi } } else { GridStyle::Shaded };
    write_atomic(&a.out, &render_grid(&grid, a.scale, style).to_png()?)
}

fn plan(a: PlanArgs) -> Result<()> {
    check_parent(&a.out)?;
    anyhow::ensure!((64..=8000).contains(&a.size), "--size must be 64 to 8000 pixels, found {}", a.size);
    let world = load_world(&a.world)?;
    let cfg = SimConfig { strategy: strategy(a.strategy), ..SimConfig::default() };
    let mut poses = Vec::new();
    for place in 0..world.places.len() {
        for case in 0..a.poses {
            let (start, rel) = case_poses(&world, place, &cfg, a.seed, case)
                .with_context(|| format!("sampling poses in place '{}'", world.places[place].name))?;
            // Mark each distinct position once, facing the start heading.
            let mut last = None;
            for p in rel {
                let pos = (p.x_m, p.y_m);
                if last != Some(pos) {
                    last = Some(pos);
                    let w = start.compose(&p);
                    poses.push(sensorlog::Pose2::new(w.x_m, w.y_m, start.heading_rad));
                }
            }
        }
    }
    let img = render_world(&world, &poses, a.size)?;
    write_atomic(&a.out, &img.to_png()?)?;
    Ok(())
}
