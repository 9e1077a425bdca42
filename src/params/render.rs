//! Rendering options of a scenario (`[render]`): plain parameters, below both
//! the scenario (which embeds them) and the renderers (which read them).

use serde::{Deserialize, Serialize};

use super::decl::param_table;

param_table! {
    /// Rendering options stored with the scenario (`[render]`).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct RenderParams [r] {
        links: bool = true, any, "", option, "Draw lines between defense agents within communication radius (with `sensing.line_of_sight`, only the links no obstacle cuts: the links that are up)";
        max_links: u32 = 12, int(0, 64), "", choice, "At most this many links drawn per agent (first partners in grid order)";
        rings: bool = true, any, "", option, "Draw the target rings as faint circles";
        camera_center: Option<super::Point> = None, real(> -1e8, < 1e8), "world units", option, "Fixed camera centre (`dim` components); absent: each frame's camera fits every agent and the rings (a figure's panels share one)";
        camera_width: f32 = 200.0, real(> 0.0, < 1e8), "world units", choice, "Width of the fixed camera";
        agent_size_px: f32 = 6.0, real(>= 0.5, <= 100.0), "pixels", choice, "Agent triangle half-length";
    }
}
