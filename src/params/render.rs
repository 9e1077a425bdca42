//! Rendering options of a scenario (`[render]`): plain parameters, below both
//! the scenario (which embeds them) and the renderers (which read them).

use serde::{Deserialize, Serialize};

/// Rendering options stored with the scenario (`[render]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderParams {
    /// Draw lines between defense agents within communication radius. Default: true.
    pub links: bool,
    /// At most this many links drawn per agent (to its nearest-in-grid-order partners). Default: 12.
    pub max_links: u32,
    /// Draw the target rings as faint circles. Default: true.
    pub rings: bool,
    /// Fixed camera centre (world units); absent: the camera fits every agent and both groups' rings.
    pub camera_center: Option<[f32; 2]>,
    /// Fixed camera width (world units) with `camera_center`. Default: 200.
    pub camera_width: f32,
    /// Agent triangle half-length in pixels. Default: 6.
    pub agent_size_px: f32,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self { links: true, max_links: 12, rings: true, camera_center: None, camera_width: 200.0, agent_size_px: 6.0 }
    }
}
