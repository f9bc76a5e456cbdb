"""`drake-sparse verify`: a design file re-checked from the command line."""

import json

from drake_sparse.cli.main import main


def _design_file(tmp_path):
    path = tmp_path / "d.json"
    code = main(["design", "--model", "lti", "--num-bars", "2", "--gamma0",
                 "0.5", "--sqrt-gamma-ub", "14", "-o", str(path)])
    assert code == 0
    return path


def test_verify_accepts_the_file_design_wrote(tmp_path, capsys):
    path = _design_file(tmp_path)
    capsys.readouterr()
    assert main(["verify", str(path)]) == 0
    assert main(["verify", "--recertify", str(path)]) == 0
    out = capsys.readouterr().out
    assert "invariants and certificate fingerprints checked" in out
    assert "re-certified from the file's data" in out


def test_verify_refuses_an_edited_file_in_one_line(tmp_path, capsys):
    path = _design_file(tmp_path)
    d = json.loads(path.read_text())
    d["gamma0"] = 0.25  # tighter than what the certificate checked (0.5)
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["verify", str(edited)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "key 'gamma0'" in err[0]
