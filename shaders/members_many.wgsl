// members_many.wgsl: the prelude of an ensemble (composed before
// common.wgsl): one Params and one Step per member in storage arrays, and the
// member of every agent. A kernel enters an agent's member first, which
// copies that member's constants into the private P and S.

var<storage, read> member_params: array<Params>;
var<storage, read> member_steps: array<Step>;
var<storage, read> member_of: array<u32>;
var<private> P: Params;
var<private> S: Step;

// Agents of all members together.
fn n_all() -> u32 {
    return member_params[0].n_all;
}

// Buckets of all members' grid tables.
fn table_all() -> u32 {
    return member_params[0].table_all;
}

// The member of agent i.
fn member_index(i: u32) -> u32 {
    return member_of[i];
}

// Loads member m's constants into P and S.
fn enter_member(m: u32) {
    P = member_params[m];
    S = member_steps[m];
}

// Loads the constants of agent i's member; false when i is past the last agent.
fn enter_agent(i: u32) -> bool {
    if (i >= n_all()) {
        return false;
    }
    enter_member(member_of[i]);
    return true;
}

// Members of the ensemble.
fn n_members() -> u32 {
    return arrayLength(&member_params);
}
