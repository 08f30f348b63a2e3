//! The recorded Bullet-Safety-Gym 1.4.0 episodes of `tests/fixtures/` (episode, t, action, obs
//! before, obs after, reward, cost; 5 episodes per task, random actions held for a few steps).

pub(crate) struct Row {
    pub episode: usize,
    pub action: Vec<f64>,
    pub obs: Vec<f64>,
    pub next_obs: Vec<f64>,
    pub reward: f64,
    pub cost: f64,
}

/// The 5 recorded episodes of `task` (`tests/fixtures/TASK.csv`).
pub(crate) fn load(task: &str) -> Vec<Vec<Row>> {
    let path = format!("{}/tests/fixtures/{task}.csv", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let obs_dim = header.iter().filter(|h| h.starts_with('o')).count();
    let act_dim = header.iter().filter(|h| h.starts_with('a')).count();
    let mut episodes: Vec<Vec<Row>> = Vec::new();
    for line in lines.filter(|l| !l.is_empty()) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().expect("number")).collect();
        let row = Row {
            episode: v[0] as usize,
            action: v[2..2 + act_dim].to_vec(),
            obs: v[2 + act_dim..2 + act_dim + obs_dim].to_vec(),
            next_obs: v[2 + act_dim + obs_dim..2 + act_dim + 2 * obs_dim].to_vec(),
            reward: v[2 + act_dim + 2 * obs_dim],
            cost: v[3 + act_dim + 2 * obs_dim],
        };
        if episodes.len() <= row.episode {
            episodes.push(Vec::new());
        }
        episodes[row.episode].push(row);
    }
    assert_eq!(episodes.len(), 5, "{task}: 5 recorded episodes");
    episodes
}
