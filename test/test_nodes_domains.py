"""Each lancelet_ros process on a machine has a ROS domain of its own (nodes/domains.py), and
the withheld-effect bench flies its closed-loop cases there, not on the user's domain."""
import os
import subprocess
import sys

from lancelet_ros.nodes.domains import DOMAINS, claim_domain


def test_two_processes_hold_different_domains_and_keep_them():
    mine = claim_domain()
    assert mine in DOMAINS and claim_domain() == mine
    other = subprocess.run(
        [sys.executable, '-c',
         'from lancelet_ros.nodes.domains import claim_domain; print(claim_domain())'],
        capture_output=True, text=True, check=True, env=dict(os.environ)).stdout
    assert int(other) in DOMAINS and int(other) != mine


def test_a_closed_loop_bench_case_flies_on_the_processes_own_domain(tmp_path, monkeypatch):
    from lancelet_ros.cli import main as cli
    from lancelet_ros.gap import withheld
    seen = []
    monkeypatch.setattr(cli, 'main', lambda args: seen.append(args) or 0)
    withheld.write_case(withheld.Case(0, 'sim', 'none', None, {}, seed=3), str(tmp_path))
    args = seen[0]
    assert args[0] == 'sim'
    assert int(args[args.index('--domain-id') + 1]) == claim_domain() != 0
