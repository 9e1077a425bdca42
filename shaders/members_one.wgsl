// members_one.wgsl: the prelude of a single simulation (composed before
// common.wgsl): its Params and Step are uniforms, read directly.

var<uniform> P: Params;
var<uniform> S: Step;

// Agents of the simulation.
fn n_all() -> u32 {
    return P.n_all;
}

// Buckets of the grid table.
fn table_all() -> u32 {
    return P.table_all;
}

// The member of agent i (there is one).
fn member_index(i: u32) -> u32 {
    return 0u;
}

// Nothing to load: P and S are the simulation's.
fn enter_member(m: u32) {}

// False when i is past the last agent.
fn enter_agent(i: u32) -> bool {
    return i < P.n_all;
}

// Members of the simulation.
fn n_members() -> u32 {
    return 1u;
}
