"""Every node declares exactly the parameters of its settings dataclasses' table, no other."""

import importlib
import importlib.util
from pathlib import Path

from line_follow_contract.parameters import own_parameter_names
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _documented_nodes() -> tuple:
    """Return ``(executable, 'module:Class')`` of every node the README documents."""
    spec = importlib.util.spec_from_file_location('node_reference',
                                                  ROOT / 'tools' / 'node_reference.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.NODES


@pytest.mark.parametrize('executable, target', _documented_nodes())
def test_a_node_declares_the_parameters_of_its_table_only(context, executable, target):
    module_name, class_name = target.split(':')
    module = importlib.import_module(module_name)
    node = getattr(module, class_name)(context=context)
    try:
        table = module.PARAMETERS
        assert own_parameter_names(node) == set(table), executable
        for name, spec in table.items():
            assert node.get_parameter(name).value == spec.default, name
            descriptor = node.describe_parameter(name)
            assert descriptor.description == spec.description, name
            assert descriptor.additional_constraints == spec.constraints, name
    finally:
        node.destroy_node()
