//! The radial structure the branch flow model needs: every in-service branch oriented
//! away from the slack bus (parent → child), found by a breadth-first search. A meshed
//! feeder or an island is refused with the bus at fault.

use std::collections::VecDeque;

use super::input::DayData;
use super::BaselineError;

/// A branch oriented away from the slack: `parent → child`, per unit.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeBranch {
    pub parent: usize,
    pub child: usize,
    pub r_pu: f64,
    pub x_pu: f64,
    /// Index into `DayData::branches`.
    pub data_index: usize,
}

/// The oriented branches, and for each bus its parent branch and child branches.
#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    pub branches: Vec<TreeBranch>,
    pub parent_of: Vec<Option<usize>>,
    pub children: Vec<Vec<usize>>,
}

impl Tree {
    /// Orients the in-service branches of `d` away from its slack bus.
    pub fn orient(d: &DayData) -> Result<Tree, BaselineError> {
        let n = d.buses.len();
        let id = |i: usize| d.buses[i].id;
        if d.branches.len() + 1 != n {
            return Err(BaselineError::Unsupported(format!(
                "{} in-service branches for {n} buses: the branch flow model needs a radial \
                 feeder (n − 1 branches)",
                d.branches.len()
            )));
        }
        let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (k, b) in d.branches.iter().enumerate() {
            if b.from >= n || b.to >= n || b.from == b.to {
                let msg = format!("branch {k} joins bus indices {} and {}", b.from, b.to);
                return Err(BaselineError::Unsupported(msg));
            }
            adj[b.from].push(k);
            adj[b.to].push(k);
        }
        let mut tree = Tree {
            branches: Vec::with_capacity(n - 1),
            parent_of: vec![None; n],
            children: vec![Vec::new(); n],
        };
        let mut seen = vec![false; n];
        seen[d.slack] = true;
        let mut queue = VecDeque::from([d.slack]);
        while let Some(i) = queue.pop_front() {
            for &k in &adj[i] {
                let b = &d.branches[k];
                let j = if b.from == i { b.to } else { b.from };
                if seen[j] {
                    continue;
                }
                seen[j] = true;
                let at = tree.branches.len();
                tree.branches.push(TreeBranch {
                    parent: i,
                    child: j,
                    r_pu: b.r_pu,
                    x_pu: b.x_pu,
                    data_index: k,
                });
                tree.parent_of[j] = Some(at);
                tree.children[i].push(at);
                queue.push_back(j);
            }
        }
        if let Some(j) = seen.iter().position(|s| !s) {
            let msg = format!(
                "bus {} is not connected to the slack bus {}",
                id(j),
                id(d.slack)
            );
            return Err(BaselineError::Unsupported(msg));
        }
        Ok(tree)
    }
}

/// Device tags for names: `18` for the only device of its kind at bus 18, `18_n1` (the
/// device's index) when two of a kind share a bus.
pub fn device_tags(buses: &[usize], d: &DayData) -> Vec<String> {
    buses
        .iter()
        .enumerate()
        .map(|(k, &b)| {
            if buses.iter().filter(|&&o| o == b).count() > 1 {
                format!("{}_n{k}", d.buses[b].id)
            } else {
                d.buses[b].id.to_string()
            }
        })
        .collect()
}
