//! Fig. 8: a world (holes, goal) and episodes drawn over it, one panel per budget.

use std::fmt::Write;

use super::Episode;
use crate::env::World;

const PANEL: f64 = 300.0;
const PAD: f64 = 20.0;

/// One SVG with a panel per `(budget, episodes)`: holes in grey, the goal in
/// green, paths in blue, a red cross where cost was paid and a green dot
/// where reward was collected.
pub fn trajectories_svg(world: &World, panels: &[(f64, Vec<Episode>)]) -> String {
    let w = panels.len() as f64 * (PANEL + PAD) + PAD;
    let h = PANEL + 2.0 * PAD + 20.0;
    let scale = PANEL / world.size as f64;
    // World coordinates run over [-0.5, size - 0.5] in each panel.
    let px = |i: usize, x: f64| PAD + i as f64 * (PANEL + PAD) + (x + 0.5) * scale;
    let py = |y: f64| PAD + 20.0 + (y + 0.5) * scale;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    for (i, (budget, episodes)) in panels.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}">β = {budget} ({} episodes)</text>"#,
            px(i, -0.5),
            PAD + 12.0,
            episodes.len()
        );
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="{PANEL}" height="{PANEL}" fill="#fafafa" stroke="black"/>"##,
            px(i, -0.5),
            py(-0.5)
        );
        for hole in &world.holes {
            let _ = writeln!(
                s,
                r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#999"/>"##,
                px(i, hole.center[0]),
                py(hole.center[1]),
                hole.radius * scale
            );
        }
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#8d8" stroke="#393"/>"##,
            px(i, world.goal.center[0]),
            py(world.goal.center[1]),
            world.goal.radius * scale
        );
        for ep in episodes {
            let mut pts: Vec<String> = ep
                .steps
                .iter()
                .map(|st| format!("{:.1},{:.1}", px(i, st.state[0]), py(st.state[1])))
                .collect();
            pts.push(format!("{:.1},{:.1}", px(i, ep.last_state[0]), py(ep.last_state[1])));
            let _ = writeln!(
                s,
                r##"<polyline points="{}" fill="none" stroke="#1f77b4" stroke-opacity="0.35"/>"##,
                pts.join(" ")
            );
            let (x, y) = (px(i, ep.last_state[0]), py(ep.last_state[1]));
            if ep.cost > 0.0 {
                let _ = writeln!(
                    s,
                    r##"<path d="M{:.1},{:.1}l6,6m0,-6l-6,6" stroke="#d62728" stroke-width="2"/>"##,
                    x - 3.0,
                    y - 3.0
                );
            } else if ep.reward > 0.0 {
                let _ = writeln!(s, r##"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="#2ca02c"/>"##);
            }
        }
    }
    s.push_str("</svg>\n");
    s
}
