"""One source for every parameter: the params file and the docs' tables are what the
settings classes generate; bad values are refused naming the parameter."""
import pytest

from slq_mpc.errors import ConfigError
from slq_mpc.ros.parameter_files import check, node_settings, params_file_text
from slq_mpc.settings import from_flat, specs


def test_parameters_generated_files_are_current():
    assert check() == [], 'run `slq-mpc params --write`'


def test_parameters_every_node_parameter_is_in_the_params_file():
    text = params_file_text()
    for node, cls in node_settings().items():
        for s in specs(cls):
            assert f'    {s.name}:' in text, (node, s.name)
            assert s.doc, (node, s.name)


@pytest.mark.parametrize('name,value,words', [
    ('plan_timeout_s', -1.0, 'plan_timeout_s=-1.0 s is not in (0, 60]'),
    ('estimator.gate_sigma', 'x', 'estimator.gate_sigma='),
    ('gates.max_speed_mps', 0.0, 'gates.max_speed_mps=0.0'),
    ('policy_form', 'cubic', "policy_form='cubic' is not one of affine, tracking"),
    ('no_such_parameter', 1.0, "unknown parameter 'no_such_parameter'"),
])
def test_parameters_bad_values_name_the_parameter(name, value, words):
    cls = node_settings()['controller']
    with pytest.raises(ConfigError) as err:
        from_flat(cls, {name: value})
    assert words in str(err.value)
