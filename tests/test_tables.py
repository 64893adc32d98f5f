"""regq_agent.experiments.tables: a spread over seeds is printed only where there are seeds."""

from regq_agent.experiments.tables import ablation_table, plus_minus


def test_one_seed_has_no_spread_over_seeds_and_says_so():
    assert plus_minus(-15.38, "") == "-15.38 (one seed)"
    assert plus_minus(2.5, 1.25) == "+2.5 +- 1.25"
    row = {"variant": "faithful", "what": "the paper's RL stage", "seeds": "0",
           "pct_pretrained_mean": 86.99, "pct_best_mean_rl": 71.61, "gain_best_rl": -15.38,
           "gain_best_rl_std": "", "pct_last_mean": 64.29, "gain_last": -22.7,
           "gain_last_std": "", "seeds_vs_fixed": ""}
    table = ablation_table([row])
    assert "-15.38 (one seed)" in table and "+- 0.0" not in table
