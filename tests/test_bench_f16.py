"""bench.f16's closed-loop figures: the end-to-end rate counts the runs' inputs and
records, so it is below the rate of the compiled flight alone."""
import pytest

from bench.f16 import measure_closed_loop


@pytest.mark.slow
def test_end_to_end_closed_loop_counts_inputs_flight_and_record():
    r = measure_closed_loop(quick=True, aero="lofi")
    e2e = r["lofi_closed_loop_end_to_end_steps_per_cpu_s"]
    flight = r["lofi_closed_loop_records_batch_steps_per_cpu_s"]
    share = r["lofi_closed_loop_inputs_share_of_end_to_end"]
    assert 0.05 < share < 1.0                  # building the inputs is real work
    assert e2e < flight                        # the flight alone is only part of it
    assert r["lofi_closed_loop_end_to_end_steps_per_s_per_core"] > 0
