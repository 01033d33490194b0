"""Both grammars through nltk's ViterbiParser, and reverse parsing into commands."""

import pytest

from pipeline.grammar import ParseError, categorize
from pipeline.grammars import parse, uniform_lexicon

# Yang et al. 2015, Table 4: (visual sentence, printed command lines), ground truth and learned.
YANG_TABLE_4 = [
    ("LH PoS Knife Cut RH PrS Tofu", ["Grasp PoS(LH, Knife)", "Grasp PrS(RH, Tofu)", "Action Cut(Knife, Tofu)"]),
    ("LH PoS Knife Cut RH PrS Bowl", ["Grasp PoS(LH, Knife)", "Grasp PrS(RH, Bowl)", "Action Cut(Knife, Bowl)"]),
    ("LH PoS Blender Blend RH PrL Bowl", ["Grasp PoS(LH, Blender)", "Grasp PrL(RH, Bowl)", "Action Blend(Blender, Bowl)"]),
    ("LH PoS Bowl Pour RH PoL Bowl", ["Grasp PoS(LH, Bowl)", "Grasp PoL(RH, Bowl)", "Action Pour(Bowl, Bowl)"]),
    ("LH PoS Tongs Grip Chicken", ["Grasp PoS(LH, Tongs)", "Action Grip(Tongs, Chicken)"]),
    ("LH PoS Chicken Cut Chicken", ["Grasp PoS(LH, Chicken)", "Action Cut(Chicken, Chicken)"]),
    ("LH PoS Brush Spread RH PrS Corn", ["Grasp PoS(LH, Brush)", "Grasp PrS(RH, Corn)", "Action Spread(Brush, Corn)"]),
    ("LH PoS Tongs Grip Steak", ["Grasp PoS(LH, Tongs)", "Action Grip(Tongs, Steak)"]),
    ("LH PoS Spreader Spread RH PrL Bread", ["Grasp PoS(LH, Spreader)", "Grasp PrL(RH, Bread)", "Action Spread(Spreader, Bread)"]),
    ("LH PoS Spreader Spread RH PrL Bowl", ["Grasp PoS(LH, Spreader)", "Grasp PrL(RH, Bowl)", "Action Spread(Spreader, Bowl)"]),
    ("LH PoL Mustard Spread RH PrS Bread", ["Grasp PoL(LH, Mustard)", "Grasp PrS(RH, Bread)", "Action Spread(Mustard, Bread)"]),
    ("LH PoS Spatula Stir RH PrS Bowl", ["Grasp PoS(LH, Spatula)", "Grasp PrS(RH, Bowl)", "Action Stir(Spatula, Bowl)"]),
    ("LH PoL Pepper Sprinkle RH PoL Pepper", ["Grasp PoL(LH, Pepper)", "Grasp PoL(RH, Pepper)", "Action Sprinkle(Pepper, Pepper)"]),
    ("LH PoS Knife Cut RH PrS Lemon", ["Grasp PoS(LH, Knife)", "Grasp PrS(RH, Lemon)", "Action Cut(Knife, Lemon)"]),
    ("LH PoS Knife Cut RH PrS Broccoli", ["Grasp PoS(LH, Knife)", "Grasp PrS(RH, Broccoli)", "Action Cut(Knife, Broccoli)"]),
    ("LH PoS Knife Cut RH PoL Broccoli", ["Grasp PoS(LH, Knife)", "Grasp PoL(RH, Broccoli)", "Action Cut(Knife, Broccoli)"]),
    ("LH PoS Whisk Stir RH PrL Bowl", ["Grasp PoS(LH, Whisk)", "Grasp PrL(RH, Bowl)", "Action Stir(Whisk, Bowl)"]),
]


def parse_bare(sentence, grammar):
    tokens = sentence.split()
    return parse(tokens, grammar, uniform_lexicon(tokens, grammar))


@pytest.mark.parametrize("sentence, commands", YANG_TABLE_4)
def test_yang_table_4_rows_reproduce_their_commands(sentence, commands):
    assert list(parse_bare(sentence, "yang").commands) == commands


def test_yang_ground_truth_pepper_row_needs_two_sentences():
    """GT row 9 (Sprinkle(Pepper, Bowl) with both hands on the pepper) names three
    objects; Table 3 cannot derive it from one septet (a second hand needs an
    action before it), so it is two sentences of the same clip."""
    with pytest.raises(ParseError):
        parse_bare("LH PoL Pepper RH PoL Pepper Sprinkle Bowl", "yang")
    got = parse_bare("LH PoL Pepper Sprinkle Bowl", "yang").commands + parse_bare("RH PoL Pepper", "yang").commands
    assert sorted(got) == sorted(["Grasp PoL(LH, Pepper)", "Grasp PoL(RH, Pepper)", "Action Sprinkle(Pepper, Bowl)"])


@pytest.mark.parametrize("sentence, commands", [
    ("LH_P1 pot Holding RH_P2 spoon Stir pot",
     ["Grasp(LH_P1, pot)", "Grasp(RH_P2, spoon)", "HoldFor(LH_P1, pot, RH_P2)", "Action Stir(spoon, pot)"]),
    ("RH_P2 plate Handover LH_P1 plate",
     ["Grasp(RH_P2, plate)", "Grasp(LH_P1, plate)", "HandOver(RH_P2, plate, LH_P1)"]),
    ("RH_P2 knife Cut LH_P2 meat", ["Grasp(RH_P2, knife)", "Grasp(LH_P2, meat)", "Action Cut(knife, meat)"]),
    ("RH_P1 spoon Stir pot", ["Grasp(RH_P1, spoon)", "Action Stir(spoon, pot)"]),
    ("LH_P3 bowl Holding RH_P1 spoon Transfer bowl",
     ["Grasp(LH_P3, bowl)", "Grasp(RH_P1, spoon)", "HoldFor(LH_P3, bowl, RH_P1)", "Action Transfer(spoon, bowl)"]),
])
def test_collaborative_forms(sentence, commands):
    assert list(parse_bare(sentence, "collab").commands) == commands


def test_holding_trees_are_tied_and_read_back_the_same():
    """Fig. 3 gives a Holding sentence two trees of equal probability (AP inside
    or outside the CP); both must read back as the same commands."""
    from nltk import Tree
    from pipeline.grammars import commands
    inside = Tree.fromstring("(HP (HP (H LH_P1) (O pot)) (CP (C Holding) (HP (HP (H RH_P2) (O spoon)) (AP (A Stir) (O pot)))))")
    outside = Tree.fromstring("(HP (HP (HP (H LH_P1) (O pot)) (CP (C Holding) (HP (H RH_P2) (O spoon)))) (AP (A Stir) (O pot)))")
    assert commands(inside) == commands(outside)


def test_beliefs_weight_the_terminals():
    tokens = "RH_P1 spoon Stir pot".split()
    lex = uniform_lexicon(tokens, "collab")
    sure = parse(tokens, "collab", {**lex, "A": {"Stir": 0.9, "Mix": 0.1}}).log_prob
    unsure = parse(tokens, "collab", {**lex, "A": {"Stir": 0.3, "Mix": 0.7}}).log_prob
    assert sure > unsure


def test_categories_and_unparsable_input():
    assert categorize("LH_P1 pot Holding RH_P2 spoon Stir pot".split()) == list("HOCHOAO")
    with pytest.raises(ParseError, match="no parse"):
        parse_bare("spoon Stir pot", "collab")
