//! Sensing options of a scenario (`[sensing]`, issue 22): how the defense
//! perceives threats and reaches its neighbours. This branch declares the line
//! of sight only; the uncertain-sensing keys join the same table.

use serde::{Deserialize, Serialize};

use super::decl::param_table;

param_table! {
    /// Sensing options (`[sensing]`): what blocks or degrades detection and links.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct SensingParams [sn] kernel(sensing_kernel) {
        line_of_sight: bool = false, any, "", extension, "An obstacle on the segment between two agents blocks the detection of a threat and the link between two defense agents (docs/model.md, \"Line of sight\")" => kernel;
    }
}

impl SensingParams {
    /// Whether every key has its default (the table is then left out of written scenarios).
    pub fn is_default(&self) -> bool {
        *self == SensingParams::default()
    }
}
