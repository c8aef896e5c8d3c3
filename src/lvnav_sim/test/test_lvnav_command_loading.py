"""``lvnav COMMAND`` loads only that subcommand's module (each imports its package: all
of them cost every command ~1 s); ``lvnav --help`` and an unknown command still see every
registered subcommand."""

import subprocess
import sys

from lvnav_sim.cli import EXIT_BAD_INPUT, _commands

#: Run ``lvnav ARGS`` in a fresh interpreter and print which lvnav packages it imported.
PROBE = '''
import sys
from lvnav_sim.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
loaded = sorted(m for m in sys.modules if m in ('lvnav_fusion', 'lvnav_mapmatch'))
print('LOADED', ','.join(loaded), file=sys.stderr)
sys.exit(code)
'''


def _lvnav(*args):
    proc = subprocess.run([sys.executable, '-c', PROBE, *args], capture_output=True,
                          text=True, timeout=120)
    loaded = next(ln for ln in proc.stderr.splitlines() if ln.startswith('LOADED'))
    return proc, set(filter(None, loaded.split(' ', 1)[1].split(',')))


def test_a_command_loads_only_its_own_package():
    proc, loaded = _lvnav('simulate', '--help')
    assert proc.returncode == 0 and 'usage: lvnav simulate' in proc.stdout
    assert loaded == set()                      # neither lvnav_fusion nor lvnav_mapmatch


def test_the_top_level_help_lists_every_registered_command():
    proc, loaded = _lvnav('--help')
    assert proc.returncode == 0
    listed = {ln.split()[0] for ln in proc.stdout.splitlines() if ln.startswith('    ')
              and not ln.startswith('     ')}
    assert listed >= set(_commands())
    assert loaded == {'lvnav_fusion', 'lvnav_mapmatch'}


def test_an_unknown_command_names_the_registered_ones():
    proc, _ = _lvnav('no-such-command')
    assert proc.returncode == EXIT_BAD_INPUT
    assert "invalid choice: 'no-such-command'" in proc.stderr
    assert all(name in proc.stderr for name in _commands())
