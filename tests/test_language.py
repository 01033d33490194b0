"""The corpus-guided action model: reduction, LLR, normalisation, back-off, eq. (1)."""

import gzip
import json
import math
import subprocess
import sys

import numpy as np

from pipeline import ACTIONS, ActionModel
from pipeline.language import Vocabulary, build_table, count, llr

from conftest import shared


def test_reduction_folds_inflections_phrases_and_synonyms():
    v = Vocabulary()
    assert v.reduce("Slice the tomatoes with a sharp knife.") == [("V", "Cut"), ("O", "tomato"), ("O", "knife")]
    assert v.reduce("pour olive oil into the frying pan") == [("V", "Pour"), ("O", "oil"), ("O", "pan")]
    assert v.reduce("Whisk the eggs") == [("V", "Stir"), ("O", "egg")]     # verb at clause start
    assert v.reduce("grab the whisk") == [("O", "whisk")]                 # generic verb dropped, noun kept
    assert v.reduce("diced onions and peanut butter") == [("V", "Chop"), ("O", "onion"), ("O", "peanutbutter")]


def test_llr_matches_dunning_by_hand():
    k11, k12, k21, k22 = 10, 20, 30, 940
    n = k11 + k12 + k21 + k22
    cells = [(k11, (k11 + k12) * (k11 + k21)), (k12, (k11 + k12) * (k12 + k22)),
             (k21, (k21 + k22) * (k11 + k21)), (k22, (k21 + k22) * (k12 + k22))]
    expected = 2 * sum(k * math.log(k / (e / n)) for k, e in cells)
    assert math.isclose(float(llr(np.array(k11), np.array(k12), np.array(k21), np.array(k22))), expected)
    # below expectation: negative (a repulsion, dropped by the table)
    assert float(llr(np.array(1), np.array(99), np.array(99), np.array(1))) < 0


def test_tiny_corpus_exact_counts_normalisation_and_backoff(tmp_path):
    sentences = ["cut the tomato with the knife"] * 3 + ["stir the pot with a spoon"] * 2 + \
                ["chop the onion with the knife", "chop the onion with the knife", "peel the onion"]
    c = count(sentences, Vocabulary())
    assert c.trigrams[("knife", "Cut", "tomato")] == 3 and c.trigrams[("tomato", "Cut", "knife")] == 3
    assert c.trigrams[("spoon", "Stir", "pot")] == 2 and c.bigrams[("Peel", "onion")] == 1
    table = build_table(c)
    path = tmp_path / "t.json"
    path.write_text(json.dumps(table))
    model = ActionModel.load(path)
    i, j = model.objects.index("knife"), model.objects.index("tomato")
    assert model.observed[i, j] and model.counts[i, j] == 3
    assert model.table[i, j].argmax() == ACTIONS.index("Cut")
    assert np.allclose(model.table.sum(axis=-1), 1.0)
    # knife–pot never co-occur: back-off from each object's own verbs
    k, p = model.objects.index("knife"), model.objects.index("pot")
    assert not model.observed[k, p]
    assert set(np.flatnonzero(model.table[k, p] > 0.01)) == {ACTIONS.index("Cut"), ACTIONS.index("Chop"),
                                                            ACTIONS.index("Stir")}


def test_eq1_is_the_belief_weighted_sum(tiny_model):
    labels = ["knife", "spoon", "meat", "pot"]
    aligned = tiny_model.aligned(labels)
    first, second = np.array([0.8, 0.2, 0, 0]), np.array([0, 0, 0.7, 0.3])
    expected = sum(first[a] * second[b] * aligned.table[a, b] for a in range(4) for b in range(4))
    assert np.allclose(aligned.predict(first, second), expected)
    assert math.isclose(aligned.predict(first, second).sum(), 1.0)


def test_unknown_labels_get_the_prior(tiny_model):
    aligned = tiny_model.aligned(["knife", "unicorn"])
    assert np.allclose(aligned.table[0, 1], tiny_model.prior)


def test_actions_cli_json_and_beliefs():
    out = subprocess.run([sys.executable, "-m", "collabviz", "actions", "knife=0.8,spoon=0.2",
                          "tomato=0.7,meat=0.3", "--json"], capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert set(ACTIONS) <= set(d) and d["backoff"] is False
    assert math.isclose(sum(d[a] for a in ACTIONS), 1.0, abs_tol=1e-4)
    assert max(ACTIONS, key=d.get) == "Cut"


EXPECT = {("knife", "tomato"): "Cut", ("knife", "meat"): "Cut", ("knife", "cabbage"): "Cut",
          ("spoon", "pot"): "Stir", ("oil", "pot"): "Pour"}


def test_build_from_the_real_corpus(tmp_path):
    files = sorted(shared("corpus").glob("*.txt.gz"))
    out = tmp_path / "table.json"
    subprocess.run([sys.executable, "-m", "collabviz", "lm", "build", "--corpus", *map(str, files),
                    "--out", str(out)], check=True, capture_output=True)
    model = ActionModel.load(out)
    assert model.provenance["sentences"] > 200_000 and model.provenance["trigrams"] > 10_000
    for (a, b), action in EXPECT.items():
        i, j = model.objects.index(a), model.objects.index(b)
        assert model.actions[int(model.table[i, j].argmax())] == action, (a, b)
    shipped = ActionModel.default()
    assert np.allclose(shipped.table, model.table, atol=1e-5), "shipped table is stale: rebuild it"


def test_gzip_detected_by_content(tmp_path):
    from pipeline.language import read_sentences
    (tmp_path / "a.txt").write_bytes(gzip.compress(b"cut the meat\n\nstir\n"))
    assert list(read_sentences([tmp_path / "a.txt"])) == ["cut the meat", "stir"]


def test_docs_table_matches_the_shipped_table():
    """docs/actions.md quotes the shipped table; a rebuild must update it."""
    from conftest import ROOT
    model = ActionModel.default()
    rows = [line.split("|")[1:-1] for line in (ROOT / "docs" / "actions.md").read_text().splitlines()
            if line.startswith("| ") and line.count("|") == 7 and "---" not in line and "tool |" not in line]
    assert len(rows) == 16
    for tool, obj, action, p, n, backoff in ([c.strip() for c in r] for r in rows):
        i, j = model.objects.index(tool), model.objects.index(obj)
        probs = model.table[i, j]
        assert model.actions[int(probs.argmax())] == action, (tool, obj)
        assert f"{probs.max():.2f}" == p and int(model.counts[i, j]) == int(n), (tool, obj)
        assert (backoff == "yes") == (not model.observed[i, j]), (tool, obj)
