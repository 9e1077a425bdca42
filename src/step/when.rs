//! When a pass of the step runs: the conditions, decided from the scenario
//! and the step, that both runners evaluate (below the runners and the list,
//! so a pass's twin may read them).

/// When a pass (or one dispatch of it) runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum When {
    /// Every step.
    Always,
    /// The adaptive model (`model = "adaptive"`), not the traditional one.
    Adaptive,
    /// The adaptive model with the skin force (`skin.enabled`).
    Skin,
    /// The adaptive model in a step with barrier units (`n_barrier > 0`).
    Reaction,
    /// A step at which the agents are renumbered by cell (`grid.reorder_every`).
    Renumber,
    /// An external force is set (Python's `Session.set_external_force`).
    External,
    /// No external force is set.
    NoExternal,
    /// The adaptive model with the clustered threat analysis (of any member).
    Clustered,
}

/// The facts a [`When`] is decided on, for one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Conditions {
    /// The adaptive model.
    pub adaptive: bool,
    /// The skin force acts.
    pub skin: bool,
    /// Barrier units act this step.
    pub reaction: bool,
    /// The agents are renumbered this step.
    pub renumber: bool,
    /// An external force is set.
    pub external: bool,
    /// Some member's threat analysis is clustered.
    pub clustered: bool,
}

impl When {
    /// Whether it holds under `c`.
    pub fn holds(self, c: &Conditions) -> bool {
        match self {
            When::Always => true,
            When::Adaptive => c.adaptive,
            When::Skin => c.adaptive && c.skin,
            When::Reaction => c.adaptive && c.reaction,
            When::Renumber => c.renumber,
            When::External => c.external,
            When::NoExternal => !c.external,
            When::Clustered => c.adaptive && c.clustered,
        }
    }
}
