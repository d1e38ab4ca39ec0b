"""eval.stats: McNemar's paired test against textbook values, and the interval and comparison helpers."""
import math

import pytest

from l2b_nav.eval.stats import MCNEMAR_EXACT_BELOW, mcnemar, t95, two_proportion_z


def _pairs(b10, b01, both=0, neither=0):
    """Paired outcomes with b10 cases where only a hits, b01 where only b hits."""
    a = [True] * b10 + [False] * b01 + [True] * both + [False] * neither
    b = [False] * b10 + [True] * b01 + [True] * both + [False] * neither
    return a, b


def test_mcnemar_chi_square_with_continuity_correction_textbook_example():
    # the 2x2 table 101 / 121 / 59 / 33 (314 pairs): (|121 - 59| - 1)^2 / 180 = 20.672, p = 5.45e-6
    a, b = _pairs(121, 59, both=101, neither=33)
    got = mcnemar(a, b)
    assert (got["b10"], got["b01"], got["discordant"], got["cases"]) == (121, 59, 180, 314)
    assert got["statistic"] == pytest.approx(61 ** 2 / 180) and got["statistic"] == pytest.approx(20.672, abs=1e-3)
    assert got["p"] == pytest.approx(5.450e-6, rel=1e-3) and got["significant"]
    assert "continuity correction" in got["test"]
    assert mcnemar(b, a)["p"] == pytest.approx(got["p"])  # two-sided: the order of the models does not matter


def test_mcnemar_exact_binomial_for_few_discordant_cases():
    # 2 vs 8 discordant: 2 * P(X <= 2), X ~ Bin(10, 1/2) = 2 * (1 + 10 + 45) / 1024 = 0.109375
    got = mcnemar(*_pairs(2, 8, both=50, neither=40))
    assert got["p"] == pytest.approx(0.109375, abs=1e-12) and got["statistic"] is None
    assert not got["significant"] and "exact binomial" in got["test"]
    # 1 vs 11: 2 * (1 + 12) / 4096 = 0.00634765625
    assert mcnemar(*_pairs(1, 11))["p"] == pytest.approx(0.00634765625, abs=1e-12)
    assert mcnemar(*_pairs(5, 5))["p"] == 1.0  # balanced: capped at 1
    assert mcnemar(*_pairs(0, 0, both=3, neither=2))["p"] == 1.0  # no discordant case: no evidence


def test_mcnemar_switches_to_chi_square_at_the_threshold_and_reads_outcome_names():
    assert MCNEMAR_EXACT_BELOW == 25
    exact = mcnemar(*_pairs(16, 8))  # 24 discordant: exact, 2 * P(X <= 8 | n = 24) = 0.1516
    assert exact["statistic"] is None and exact["p"] == pytest.approx(0.15158, abs=1e-4)
    chi = mcnemar(*_pairs(15, 10))  # 25: chi-square (5 - 1)^2 / 25 = 0.64, p = 0.4237
    assert chi["statistic"] == pytest.approx(0.64) and chi["p"] == pytest.approx(0.42371, abs=1e-4)
    a = ["success", "collision", "success", "timeout"]
    b = ["collision", "collision", "success", "success"]
    got = mcnemar(a, b, hit=lambda o: o == "success")
    assert (got["b10"], got["b01"]) == (1, 1)
    with pytest.raises(ValueError, match="3 outcomes against 2"):
        mcnemar([True] * 3, [True] * 2)


def test_t_quantiles_and_the_two_proportion_z_test():
    assert t95(1) == 12.706 and t95(3) == 3.182 and t95(11) == 2.228 and t95(100) == 2.042 and t95(0) == 12.706
    se, crit, name = two_proportion_z(10, 100, 20, 100)  # pooled p = 0.15
    assert se == pytest.approx(math.sqrt(0.15 * 0.85 * 0.02)) and crit == 1.96 and "100 vs 100" in name
