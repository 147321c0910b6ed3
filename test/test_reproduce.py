"""The reproduction command: table builder, claims, report (fast variants)."""

from __future__ import annotations

import pytest

from uwoc_ros.analysis.reproduce import cells, cli, graph_check, report
from uwoc_ros.analysis.reproduce.claims import evaluate_claims, format_claims_markdown


@pytest.fixture(scope='module')
def lqr_cell():
    return cells.run_cell([], 'lqr', 0.00025, seeds=100, steps=1200)


def test_table_builder_gives_the_reference_numbers_for_lqr(lqr_cell):
    rows = cells.table_rows([lqr_cell])
    assert len(rows) == 1
    row = rows[0]
    # NOTES, "Reference numbers under this reading": LQR 0.353 / 0.113 (measured 0.3531/0.1128)
    assert row['x2_mean'] == pytest.approx(0.3531, abs=5e-4)
    assert row['x3_mean'] == pytest.approx(0.1128, abs=5e-4)
    assert row['x2_std'] < 0.002
    assert row['paper_x2'] == 0.3508 and row['paper_x3'] == 0.1080
    assert row['x2_ratio'] == pytest.approx(row['x2_mean'] / 0.3508)
    assert row['seeds_violating'] == 100
    text = report.format_tables_text(rows)
    assert 'Table II' in text and '0.3508' in text


def test_claims_with_mpc_missing(lqr_cell):
    missing = cells.Cell('mpc', 0.00025, 'table', error='no mpc')
    claims = evaluate_claims([lqr_cell, missing], 1.5, 0.1)
    assert claims[0].verdict == 'n/a'
    markdown = format_claims_markdown(claims)
    assert all(line.replace('\\|', '').count('|') == 4 for line in markdown.splitlines())
    lqr_claim = next(c for c in claims if c.claim.startswith('LQR does not fulfil'))
    assert lqr_claim.verdict == 'holds' and '100/100' in lqr_claim.measured
    rows = cells.table_rows([lqr_cell, missing])
    assert 'not available' in report.format_tables_markdown(rows)


def test_p_does_not_violate(tmp_path):
    cell = cells.run_cell([], 'p', 0.00025, seeds=3, steps=300)
    claims = evaluate_claims([cell], 1.5, 0.1)
    p_claim = next(c for c in claims if c.claim.startswith('P does not fulfil'))
    assert p_claim.verdict == 'fails'


def test_command_writes_report_and_figures(tmp_path, capsys):
    docs = tmp_path / 'docs'
    code = cli.main(['--seeds', '3', '--steps', '300', '--setpoint-seeds', '2',
                     '--controllers', 'lqr', 'p', '--noise', '0.00025', '0.025',
                     '--jobs', '1', '--docs', str(docs), '--no-graph'])
    assert code == 0
    printed = capsys.readouterr().out
    assert 'Table II analogue' in printed and 'Table IV analogue' in printed
    text = (docs / 'reproduction.md').read_text()
    assert '[interpretation.md](interpretation.md)' in text
    assert '| LQR |' in text and 'Claims of the text' in text
    assert 'skipped (--no-graph)' in text
    for name in ('fig3_x2', 'fig4_x3', 'fig5_setpoint_change', 'fig6_u', 'tables_rmse'):
        assert (docs / 'figures' / f'{name}.png').stat().st_size > 1000
        assert f'figures/{name}.png' in text


def test_clipped_lqr_reference_row():
    cell = cells.run_cell([], 'lqr_clipped', 0.00025, seeds=10, steps=1200)
    row = cells.table_rows([cell])[0]
    # NOTES: LQR clipped to 1.5: 0.390 / 0.121
    assert row['x2_mean'] == pytest.approx(0.390, abs=1e-3)
    assert row['x3_mean'] == pytest.approx(0.121, abs=1e-3)
    assert row['max_abs_u_all'] <= 1.5 and row['seeds_violating'] == 0


def test_graph_cross_check_equals_in_process(tmp_path):
    available, why = graph_check.graph_runner_available()
    if not available:
        pytest.skip(why)
    [check] = graph_check.run_graph_checks([], ['lqr'], steps=100, work_dir=tmp_path,
                                         domain_id=65)
    assert check.status == 'ok', check.status
    assert check.max_abs_difference == 0.0      # the same bits, read from the SI topics
    assert check.graph['tracking_rmse_x2'] == pytest.approx(
        check.in_process['tracking_rmse_x2'], abs=1e-12)
    assert '| LQR | ok |' in report.format_graph_markdown([check])


def test_command_leaves_the_tracked_docs_alone_without_docs(tmp_path, monkeypatch, capsys):
    """By default the report and figures go to runs/reproduce/ (untracked), not docs/: a run
    of scripts/reproduce_paper.sh no longer leaves the tree dirty (issue 12 item 15)."""
    monkeypatch.chdir(tmp_path)
    code = cli.main(['--seeds', '2', '--steps', '100', '--setpoint-seeds', '1',
                     '--controllers', 'p', '--noise', '0.00025', '--jobs', '1', '--no-graph'])
    assert code == 0
    assert (tmp_path / 'runs' / 'reproduce' / 'reproduction.md').is_file()
    assert (tmp_path / 'runs' / 'reproduce' / 'figures' / 'fig3_x2.png').is_file()
    assert not (tmp_path / 'docs').exists()
    assert '--docs' in cli.build_parser().format_help()
