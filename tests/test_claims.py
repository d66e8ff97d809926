"""casadi_rmpc.experiments.claims: each check's semantics, bad declarations, missing results, and that every
scenario declares claims whose paths and checks are well formed."""

import pytest

import casadi_rmpc.scenarios as scenarios
from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.experiments.claims import Claim, evaluate_claims, lookup

RESULTS = {"a": {"b": [1.0, {"c": True}]}, "ratio": 1.2, "n": 0, "alpha_0.05": {"x": False}, "nan": float("nan")}


def test_lookup_reads_nested_keys_and_list_indices():
    assert lookup(RESULTS, "a/b/1/c") is True and lookup(RESULTS, "alpha_0.05/x") is False
    with pytest.raises(InvalidArgumentError, match="no 'z'"):
        lookup(RESULTS, "a/z")
    with pytest.raises(InvalidArgumentError, match="no '5'"):
        lookup(RESULTS, "a/b/5")


@pytest.mark.parametrize("claim, holds", [
    (Claim("t", "s", "a/b/1/c"), True),
    (Claim("f", "s", "alpha_0.05/x", "false"), True),
    (Claim("t2", "s", "alpha_0.05/x"), False),
    (Claim("w", "s", "ratio", "within", 1.28, tol=0.1), True),     # 1.2 / 1.28 = 0.94
    (Claim("w2", "s", "ratio", "within", 1.5, tol=0.1), False),    # 0.8
    (Claim("ge", "s", "ratio", "at_least", 1.0), True),
    (Claim("le", "s", "ratio", "at_most", 1.1, tol=0.05), False),
    (Claim("eq", "s", "n", "equals", 0), True),
    (Claim("eqlist", "s", "a/b/0", "equals", 1.0), True),
    (Claim("nan", "s", "nan", "at_least", 0.0), False),           # a NaN never satisfies a bound
])
def test_each_check(claim, holds):
    assert claim.evaluate(RESULTS)["holds"] is holds


def test_a_missing_result_is_reported_not_raised():
    entry = Claim("m", "s", "no/such").evaluate(RESULTS)
    assert entry["holds"] is None and "missing result" in entry["error"]
    entry = Claim("d", "s", "a", "at_least", 1.0).evaluate(RESULTS)  # a dict where a number belongs
    assert entry["holds"] is None and "cannot compare" in entry["error"]


def test_bad_declarations_are_refused():
    with pytest.raises(InvalidArgumentError, match="check 'about'"):
        Claim("x", "s", "a", "about", 1.0)
    with pytest.raises(InvalidArgumentError, match="needs the text's value"):
        Claim("x", "s", "a", "within")
    with pytest.raises(InvalidArgumentError, match="kind"):
        Claim("x", "s", "a", kind="promise")
    with pytest.raises(InvalidArgumentError, match="repeat"):
        evaluate_claims([Claim("x", "s", "a"), Claim("x", "s", "b")], RESULTS)


@pytest.mark.parametrize("scenario_id", scenarios.ids())
def test_every_scenario_declares_claims(scenario_id):
    claims = scenarios.load(scenario_id).CLAIMS
    assert claims and all(isinstance(c, Claim) for c in claims)
    names = [c.name for c in claims]
    assert len(set(names)) == len(names)
