//! The constrained network of the defense (`[network]`, issue 22): a delay
//! in steps, a loss probability and a bandwidth on the alerts that travel
//! over the communication links and on the threat reports that reach the
//! threat analysis. Every key at its default 0 is today's network, byte for
//! byte (the table is then left out of written scenarios). The equations:
//! docs/model.md, "A constrained network (issue 22)".

use serde::{Deserialize, Serialize};

use super::decl::param_table;

/// The most neighbours a defender may relay to per step (`network.bandwidth`):
/// the size of the relay selection's private array in `shaders/network.wgsl`.
pub const MAX_RELAY: usize = 32;

/// The most steps of delay (`network.delay_steps`): the host's ring of
/// delayed reductions holds this many plus one.
pub const MAX_DELAY: usize = 64;

param_table! {
    /// The network's constraints (`[network]`); all zero: an ideal network.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    pub struct NetworkParams [n] kernel(network_kernel) {
        delay_steps: u32 = 0, int(0, MAX_DELAY), "steps", extension, "Delay `k` of every message: an alert sent at step `s` reaches a linked neighbour at `s + k`, and the threat analysis of step `t` sees the reports of step `t - k`; 0: the same step (the paper's)" => kernel as net_delay;
        loss: f32 = 0.0, real(>= 0.0, <= 1.0), "", extension, "Probability `p` that a link drops a step's message (one draw per link and step, the same for both ends) and that a defender's report of a threat is lost (one draw per defender, threat and step); 0: nothing is lost" => kernel as net_loss;
        bandwidth: u32 = 0, int(0, MAX_RELAY), "messages / step", extension, "The most linked neighbours `m` a defender relays its alert to per step (chosen by a fresh random order each step); 0: unlimited" => kernel as net_bandwidth;
    }
}

impl NetworkParams {
    /// Whether every key is at its default (an ideal network: the table is left
    /// out of written scenarios, and no network pass runs).
    pub fn is_ideal(&self) -> bool {
        *self == NetworkParams::default()
    }
}
