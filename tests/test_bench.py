"""The benchmark measures what it says: a breakable packing with contact active."""

from fdem_core.bench import benchmark_breakable_packing


def test_benchmark_has_cies_and_active_contacts():
    result = benchmark_breakable_packing(n_quads=400, steps=20, warmup=50)
    assert result["n_cie"] > result["n_quads"]  # a CIE on every internal edge
    assert result["contacts"] > 0
    assert result["element_steps_per_second"] > 0
