//! The paper's own numbers, copied from its text (`/work/shared/paper/`, Section 5.2): the
//! "Total Rewards" of Tables 1 and 2, one per env in the column order Waterworld,
//! Multi-walker, Multi-ant. The paper gives means only, no interval and no seed count (A.2
//! says ten seeds per env). Both tables are in Section 5.2, "Results and analysis"; the
//! text copy carries no page numbers, so the citation is by table and section.

/// Where the numbers come from, for the reports.
pub const SOURCE: &str =
    "Structural Multi-Agent Learning, Section 5.2, Tables 1 and 2 (total rewards)";

/// Table 1 (Section 5.2): (shared messages, shared rewards) → total reward per env,
/// in the paper's row order.
pub const TABLE1: [((bool, bool), [f64; 3]); 4] = [
    ((false, false), [472.33, 30.64, 67.29]),
    ((true, false), [660.10, 52.82, 106.21]),
    ((false, true), [625.59, 48.76, 90.80]),
    ((true, true), [812.45, 70.68, 126.11]),
];

/// Table 2 (Section 5.2), λ = 0: graph kind (the `smal.graph` value) and its row name
/// → total reward per env.
pub const TABLE2: [(&str, &str, [f64; 3]); 2] = [
    ("learned", "Graph", [812.45, 70.68, 126.11]),
    ("mean", "Mean", [636.92, 59.34, 115.70]),
];

/// The paper's column names of the three envs.
pub const ENV_NAMES: [&str; 3] = ["Waterworld", "Multi-walker", "Multi-ant"];
