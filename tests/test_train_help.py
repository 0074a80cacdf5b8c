"""reff_train --help explains every option with the docstring of its config field."""

from dataclasses import fields, is_dataclass
import typing

from reff_policy.config import field_docs, parser_for, TrainConfig
from reff_policy.train import main


def options(config_type: type, prefix: str = '') -> list[tuple[str, type, str]]:
    """Return (option, config class, field name) for every option the parser makes."""
    hints = typing.get_type_hints(config_type)
    found = []
    for item in fields(config_type):
        if item.name == 'extra':
            continue
        if is_dataclass(hints[item.name]):
            flat = item.metadata.get('flat', False)
            found += options(hints[item.name], prefix if flat else f'{prefix}{item.name}-')
        else:
            found.append((f'--{prefix}{item.name}'.replace('_', '-'), config_type, item.name))
    return found


def test_every_option_has_its_fields_docstring_as_help_with_the_default(capsys):
    listed = options(TrainConfig)
    assert len(listed) > 60
    parser = parser_for(TrainConfig, 'test')
    by_option = {a.option_strings[0]: a for a in parser._actions if a.option_strings}
    for option, owner, name in listed:
        doc = field_docs(owner).get(name)
        assert doc, f'{owner.__name__}.{name} has no docstring'
        assert by_option[option].help.replace('%%', '%') == doc, option
    assert field_docs(TrainConfig)['seed'] == 'Seeds Python, NumPy, torch and every environment.'
    # As the user sees it: help text and default together, also for a '%' in a docstring.
    try:
        main(['--help'])
    except SystemExit as stop:
        assert stop.code == 0
    shown = ' '.join(capsys.readouterr().out.split())
    assert ('--rollout-steps ROLLOUT_STEPS Steps per environment between updates' in shown)
    assert '--ngu-k NGU.K' in shown and '(default: 10)' in shown
    assert "Adam's step size (Table 2). (default: 0.0001)" in shown
