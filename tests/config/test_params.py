"""Parameter file: defaults traceable to the paper, overrides, and bad input refused."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import cross_section_cm2, load_params, muscle_gains


def test_defaults_are_the_papers_numbers():
    p = load_params()
    assert p.controller.kp == [185.0, 185.0, 0.0]  # App. A
    assert p.controller.kd_over_kp == 0.75  # App. A
    assert p.controller.rho_rad_s == 30.0  # Eq. 5
    assert p.controller.rate_hz == 1000.0  # Section 3.1
    R = np.array(p.muscles.moment_arms_m)
    assert R[:, 2].tolist() == [0.132, -0.132, 0, 0, 0, 0]
    assert R[:, 1].tolist() == [0, 0, 0.049, -0.049, 0, 0]  # knee row 2 sign: SPEC 2
    assert R[:, 0].tolist() == [0, 0, 0, 0, 0.036, -0.036]


def test_stiffness_units_and_ratios():
    k_pass, b_pass, k_act, b_act = muscle_gains(load_params())
    # App. A in N/mm -> N/m (SPEC 2): 2.1378 N/mm = 2137.8 N/m
    np.testing.assert_allclose(k_pass, [2137.8, 2137.8, 2109.7, 2109.7, 407.9, 407.9])
    np.testing.assert_allclose(k_act, 3 * k_pass)
    np.testing.assert_allclose(b_pass, k_pass / 10)
    np.testing.assert_allclose(b_act, k_act / 10)


def test_no_passive_zeroes_only_the_passive_part():
    k_pass, b_pass, k_act, _ = muscle_gains(load_params().with_updates({"muscles.passive": False}))
    assert not k_pass.any() and not b_pass.any()
    assert k_act[0] == pytest.approx(3 * 2137.8)


def test_user_file_overrides_a_subset(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[controller]\nkp = [10.0, 20.0, 0.0]\n[simulation]\nduration_s = 3.0\n")
    p = load_params(f)
    assert p.controller.kp == [10.0, 20.0, 0.0]
    assert p.simulation.duration_s == 3.0
    assert p.controller.kd_over_kp == 0.75  # untouched keys keep defaults


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[controller]\nkp = [1.0, 2.0]\n", "'controller.kp'"),
        ("[controller]\nkp = [1.0, -2.0, 0.0]\n", "'controller.kp.1'"),
        ("[controller]\nrho_rad_s = nan\n", "'controller.rho_rad_s'"),
        ("[controller]\nrho_rad_s = inf\n", "'controller.rho_rad_s'"),
        ("[controler]\nkp = 1\n", "unknown key 'controler'"),
        ("[controller]\nkpp = 1\n", "unknown key 'controller.kpp'"),
        ("controller = 3\n", "'controller' must be a table"),
        ("[controller]\nvariant = 'fuzzy'\n", "'controller.variant'"),
        ("[muscles]\nmoment_arms_m = [[0, 0, 1]]\n", "'muscles.moment_arms_m'"),
        ("[simulation]\nplant_timestep_s = 0.002\n", "at most 0.001"),
        ("x = [\n", "not valid TOML"),
    ],
)
def test_bad_files_name_file_key_and_reason(tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(InputError) as exc:
        load_params(f)
    msg = str(exc.value)
    assert str(f) in msg and needle in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read parameter file"):
        load_params(tmp_path / "nope.toml")


DOES_NOT_DIVIDE = (
    "simulation.plant_timestep_s=0.0003 does not divide the controller period 1/1000.0 s"
)


def test_timestep_must_divide_the_controller_period():
    """Validation refuses it (Params' model validator), with the message the CLI prints."""
    with pytest.raises(InputError) as exc:
        load_params().with_updates({"simulation.plant_timestep_s": 0.0003})
    assert str(exc.value) == DOES_NOT_DIVIDE
    assert load_params().with_updates({"simulation.plant_timestep_s": 0.00025}).substeps() == 4
    p = load_params().with_updates({"controller.rate_hz": 500.0})
    assert p.substeps() == 4  # 2 ms / 0.5 ms


def test_a_file_whose_timestep_does_not_divide_is_refused(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[simulation]\nplant_timestep_s = 0.0003\n")
    with pytest.raises(InputError) as exc:
        load_params(f)
    assert str(exc.value) == DOES_NOT_DIVIDE


def test_cross_sections_are_back_solved_from_the_papers_stiffness():
    """The paper prints K_pass (App. A) and the constant 703.2 N/m per cm^2 (2.1.1) but no
    area: the areas are K / 703.2. Independent reference: App. A's printed numbers, typed here
    from the paper, and one hand division (2137.8 N/m / 703.2 = 3.0401 cm^2)."""
    app_a_k_n_per_mm = [2.1378, 2.1378, 2.1097, 2.1097, 0.4079, 0.4079]  # paper App. A
    p = load_params()
    assert p.muscles.passive_stiffness_N_per_mm == app_a_k_n_per_mm
    assert p.muscles.stiffness_per_area_N_per_m_per_cm2 == 703.2  # paper 2.1.1
    assert cross_section_cm2(p)[0] == pytest.approx(3.0401, abs=1e-4)
    np.testing.assert_allclose(cross_section_cm2(p) * 703.2 / 1000.0, app_a_k_n_per_mm, rtol=1e-12)


def test_the_parameter_file_does_not_attribute_the_areas_to_the_paper():
    from biobalance.config.params import default_text

    text = default_text()
    assert "back-solved" in text and "prints no area" in text


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("disturbances.sensor_noise_deg", [1e6, 0.0, 0.0]),
        ("disturbances.sensor_noise_deg", [0.0, 90.5, 0.0]),
        ("disturbances.sensor_bias_deg", [0.0, 0.0, -91.0]),
    ],
)
def test_a_sensor_error_past_a_servos_travel_is_refused(key, value):
    """A pot's noise or bias beyond +-90 deg (a hobby servo's whole travel) measures no joint:
    refused in one line naming the key; +-90 itself is still a value."""
    base = load_params()
    with pytest.raises(InputError) as exc:
        base.with_updates({key: value})
    assert key.split(".")[1] in str(exc.value) and "\n" not in str(exc.value)
    edge = [90.0 if key.endswith("noise_deg") else -90.0, 0.0, 0.0]
    assert getattr(base.with_updates({key: edge}).disturbances, key.split(".")[1]) == edge


def test_dotted_keys_spell_nested_tables_as_the_files_dotted_keys():
    import tomllib

    from biobalance.config.errors import dotted_keys

    doc = tomllib.loads(
        "[base.simulation]\nduration_s = 1.0\n[random]\n"
        "'mass_scale.trunk' = {low = 0.8, high = 1.2}\nn = 3\n"
    )
    assert dotted_keys(doc) == {
        "base.simulation.duration_s": 1.0,
        "random.mass_scale.trunk.low": 0.8,
        "random.mass_scale.trunk.high": 1.2,
        "random.n": 3,
    }
    ranges = dotted_keys(doc["random"], leaf=lambda t: "low" in t)  # a range is a value
    assert ranges == {"mass_scale.trunk": {"low": 0.8, "high": 1.2}, "n": 3}
