//! `placelearn worlds`.

use super::load_world;
use crate::args::{WorldArgs, WorldsArgs};
use anyhow::Result;
use serde_json::json;
use sonar_sim::world::builtin_names;
use sonar_sim::World;
use std::io::Write;

fn describe(w: &World) -> serde_json::Value {
    json!({
        "name": w.name,
        "places": w.places.iter().enumerate().map(|(i, p)| json!({
            "name": p.name,
            "description": p.description,
            "area_m2": (p.area_m2 * 10.0).round() / 10.0,
            "neighbours": w.neighbours(i).iter().map(|&j| w.places[j].name.clone()).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

pub fn run(a: WorldsArgs) -> Result<()> {
    let names: Vec<String> = match &a.world {
        Some(w) => vec![w.clone()],
        None => builtin_names()
            .iter()
            .map(|n| if *n == "building:N" { "building:12".to_string() } else { n.to_string() })
            .collect(),
    };
    let worlds = names
        .iter()
        .map(|n| load_world(&WorldArgs { world: n.clone(), labels: a.labels.clone() }))
        .collect::<Result<Vec<_>>>()?;
    let mut out = std::io::stdout().lock();
    if a.json {
        let v: Vec<_> = worlds.iter().map(describe).collect();
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    for w in &worlds {
        tell!(out, "{} ({} places)", w.name, w.places.len())?;
        for (i, p) in w.places.iter().enumerate() {
            let nb: Vec<&str> = w.neighbours(i).iter().map(|&j| w.places[j].name.as_str()).collect();
            tell!(
                out,
                "  {:<12} {:>7.1} m2  {}  [connects: {}]",
                p.name,
                p.area_m2,
                p.description,
                if nb.is_empty() { "-".to_string() } else { nb.join(", ") }
            )?;
        }
    }
    if a.world.is_none() {
        tell!(out, "building:N takes any N from 1 to 2000 (shown: building:12); any map_server .yaml file is a world too.")?;
    }
    Ok(())
}
