//! When a pass of the step runs: the conditions, decided in one place
//! ([`Conditions::of_step`]) from the members' scenarios and parameters and
//! the step, that both runners evaluate (below the runners and the list, so a
//! pass's twin may read them).
//!
//! A mechanism that is off by a parameter's value needs no condition of its
//! own: `When::NonZero(param!(field))` holds when the `GpuParams` field is
//! non-zero, so a pass gated on its parameter costs nothing at the default 0.

use crate::analysis::ThreatAnalysis;
use crate::kernel::params::GpuParams;
use crate::params::{Analysis, DefenseModel};
use crate::scenario::Scenario;

/// The 32-bit words of [`GpuParams`] (a non-zero test reads one).
const WORDS: usize = std::mem::size_of::<GpuParams>() / 4;

/// A float parameter of [`GpuParams`], by name and byte offset: made by
/// [`param!`](crate::step::param), which checks at compile time that the
/// field exists and is an `f32`.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Param {
    /// The field's name (as the WGSL `Params` spells it).
    pub name: &'static str,
    /// Its byte offset in [`GpuParams`].
    pub offset: usize,
}

impl Param {
    /// The parameter at `offset` (use [`param!`](crate::step::param)).
    pub const fn new(name: &'static str, offset: usize) -> Self {
        assert!(offset % 4 == 0 && offset / 4 < WORDS, "a parameter is a 32-bit word of GpuParams");
        Param { name, offset }
    }
}

impl std::fmt::Debug for Param {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

/// The float field `$field` of [`GpuParams`] as a [`Param`], for
/// `When::NonZero(param!(field))`; a field that is not an `f32` of
/// `GpuParams` does not compile.
#[macro_export]
macro_rules! param {
    ($field:ident) => {
        $crate::step::when::Param::new(stringify!($field), {
            // The field is an f32 (the non-zero test reads it as one).
            const fn _is_f32(p: &$crate::kernel::params::GpuParams) -> f32 {
                p.$field
            }
            ::std::mem::offset_of!($crate::kernel::params::GpuParams, $field)
        })
    };
}
pub use crate::param;

/// When a pass (or one dispatch of it) runs.
///
/// On the CPU a condition is decided per member (each member runs its own
/// step). On the GPU an ensemble runs every pass as one dispatch over all
/// members, so a condition holds when it holds for **any** member; the kernel
/// then decides per member (it reads its member's `Params`: a member whose
/// skin force is off, whose analysis is not clustered, or whose gating
/// parameter is 0 computes nothing or adds zero). The CPU and GPU results of
/// every member therefore agree whatever the other members are.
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
    /// The member has obstacles (`[[obstacles]]`, issue 22; of any member).
    Obstacles,
    /// The float parameter is non-zero (not `0.0` nor `-0.0`): a mechanism
    /// that is off at its parameter's default 0 is not run at all.
    NonZero(Param),
}

/// The facts a [`When`] is decided on, for one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    /// Some member has obstacles.
    pub obstacles: bool,
    /// The step being simulated (the counter of the run's draws, `rng::draw_u32`;
    /// the GPU's `S.step`).
    pub step: u32,
    /// The members' parameter words, or-ed: a float word is non-zero (bar
    /// its sign bit) for some member exactly when the or is.
    params: [u32; WORDS],
}

impl Default for Conditions {
    fn default() -> Self {
        Conditions {
            adaptive: false,
            skin: false,
            reaction: false,
            renumber: false,
            external: false,
            clustered: false,
            obstacles: false,
            step: 0,
            params: [0; WORDS],
        }
    }
}

impl Conditions {
    /// The conditions of step `step_index` for `members` (a member's scenario
    /// and kernel parameters; one member on the CPU, every member of the
    /// ensemble on the GPU), with or without an external force. `reaction` is
    /// decided later, by the threat analysis ([`Conditions::analysed`]).
    pub fn of_step<'a>(
        members: impl IntoIterator<Item = (&'a Scenario, &'a GpuParams)>,
        step_index: u32,
        external: bool,
    ) -> Self {
        let mut c = Conditions { external, step: step_index, ..Conditions::default() };
        for (sc, p) in members {
            let every = sc.grid.reorder_every;
            c.adaptive |= sc.model == DefenseModel::Adaptive;
            c.skin |= sc.skin.enabled;
            c.renumber |= every > 0 && step_index % every == 0;
            c.clustered |= sc.response.analysis == Analysis::Clustered;
            c.obstacles |= !sc.obstacles.is_empty();
            let words: &[u32] = bytemuck::cast_slice(bytemuck::bytes_of(p));
            for (o, w) in c.params.iter_mut().zip(words) {
                *o |= w;
            }
        }
        c
    }

    /// Records the threat analysis of the step (every member's): barrier
    /// units act when some member has any.
    pub fn analysed<V: crate::space::Vector>(&mut self, analyses: &[ThreatAnalysis<V>]) {
        self.reaction = analyses.iter().any(|a| a.n_barrier > 0);
    }

    /// Whether parameter `p` is non-zero for some member.
    fn non_zero(&self, p: Param) -> bool {
        self.params[p.offset / 4] & 0x7fff_ffff != 0
    }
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
            When::Obstacles => c.obstacles,
            When::NonZero(p) => c.non_zero(p),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::params::MemberLayout;

    fn params(sc: &Scenario) -> GpuParams {
        GpuParams::new(sc, &MemberLayout::alone(10, 20, 64, 16))
    }

    /// `NonZero` holds when the member's value is non-zero, not at 0 or -0,
    /// and in an ensemble when any member's is (the GPU's "any member").
    #[test]
    fn non_zero_reads_the_members_parameter() {
        let sc = crate::scenario::Scenario::default();
        let eps = crate::param!(eps);
        assert_eq!(format!("{:?}", When::NonZero(eps)), "NonZero(eps)");
        let mut on = params(&sc);
        on.eps = 0.25;
        let mut off = params(&sc);
        off.eps = 0.0;
        let mut minus = params(&sc);
        minus.eps = -0.0;
        let holds =
            |ps: &[&GpuParams]| When::NonZero(eps).holds(&Conditions::of_step(ps.iter().map(|p| (&sc, *p)), 0, false));
        assert!(holds(&[&on]));
        assert!(!holds(&[&off]));
        assert!(!holds(&[&minus]));
        assert!(!holds(&[&off, &minus]), "an or of 0 and -0 is -0: still zero");
        assert!(holds(&[&off, &on]) && holds(&[&minus, &on]));
        assert!(!holds(&[]));
    }

    /// The scenario's switches are decided from any member, the renumbering from the step.
    #[test]
    fn conditions_of_a_step() {
        let mut sc = crate::scenario::Scenario::default();
        sc.grid.reorder_every = 4;
        let p = params(&sc);
        let c = Conditions::of_step([(&sc, &p)], 8, true);
        assert!(c.renumber && c.external && !c.reaction);
        assert!(!Conditions::of_step([(&sc, &p)], 9, false).renumber);
        let mut c = c;
        c.analysed(&[ThreatAnalysis::<glam::Vec2>::default(), ThreatAnalysis { n_barrier: 2, ..Default::default() }]);
        assert_eq!(When::Reaction.holds(&c), c.adaptive);
    }
}
