"""The referring expressions of the OCID-Ref proxy (`pipeline.proxies.refer`): what a person could say to
pick out one object of a `Take` (attributes, spatial relations, superlatives), in the phrasings of
`PHRASINGS`, kept only when the sentence is unambiguous.

A candidate is kept only if it picks out exactly one object among the *visible* objects of that
image (at least one pixel in the segmentation), and its referent and landmark are *referable* (a
visible box of at least `tabletop.MIN_BOX` px each way: 2x2 patches at the evaluation's 224 px).
Smaller visible objects can be seen, so a person reading the sentence would have to rule them out
too: they count as distractors but are never referred to; fully occluded ones cannot confuse anyone
looking at the image, so they are ignored. No single word may give the referent away: every
attribute a sentence names of its referent (in a relation or superlative, of its target phrase;
landmark phrases are exempt) is shared by another *noticeable* visible object (`tabletop.MIN_PIXELS`),
its `distractors`. This rules out ``colour_object`` and ``shape`` ("the red object" is true of one
object only if no other is red), so they are never chosen; their phrasings stay for the vocabulary. Relations are checked
asymmetrically: the referent must satisfy the relation clearly (the strict test) while any other
object that satisfies it even loosely makes the expression ambiguous, so borderline cases are
dropped rather than guessed. Left/right are the image's left/right (projected object centres).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .tabletop import TOUCH_STRICT, Item, SeenObject, Take

EXPRESSIONS_PER_IMAGE = 12
SIZE_WORDS = {"small": ("small", "little"), "large": ("large", "big")}
TOUCH_LOOSE = 0.01            # m: surface distance that might be called touching (`TOUCH_STRICT`: clearly)
LR_MARGIN, LR_SLACK = 48.0, 32.0          # px: clearly left of / could be called left of (objects >= 96 px)
NEAR_MARGIN = 0.03            # m by which the nearest (farthest) object must beat the runner-up

PHRASINGS = {
    "colour_shape": ("the {colour} {shape}", "the {shape} that is {colour}", "the {colour} colored {shape}"),
    "size_colour_shape": ("the {size} {colour} {shape}", "the {colour} {shape} that is {size}",
                          "the {size} {shape} that is {colour}"),
    "size_shape": ("the {size} {shape}", "the {shape} that is {size}"),
    "colour_object": ("the {colour} object", "the {colour} thing", "the {colour} one"),
    "shape": ("the {shape}", "the only {shape}"),
    "left_of": ("the {target} left of the {landmark}", "the {target} to the left of the {landmark}",
                "the {target} on the left of the {landmark}"),
    "right_of": ("the {target} right of the {landmark}", "the {target} to the right of the {landmark}",
                 "the {target} on the right of the {landmark}"),
    "on_top_of": ("the {target} on top of the {landmark}", "the {target} stacked on the {landmark}",
                  "the {target} resting on the {landmark}"),
    "under": ("the {target} under the {landmark}", "the {target} below the {landmark}",
              "the {target} supporting the {landmark}"),
    "touching": ("the {target} touching the {landmark}", "the {target} in contact with the {landmark}",
                 "the {target} pressed against the {landmark}"),
    "nearest": ("the {target} closest to the camera", "the nearest {target}", "the {target} nearest to you"),
    "farthest": ("the {target} farthest from the camera", "the farthest {target}", "the {target} at the back"),
    "leftmost": ("the leftmost {target}", "the {target} on the far left", "the {target} furthest to the left"),
    "rightmost": ("the rightmost {target}", "the {target} on the far right", "the {target} furthest to the right"),
}


@dataclass(frozen=True)
class Description:
    """The attributes a noun phrase names; unnamed ones match anything."""
    colour: str | None = None
    size: str | None = None
    shape: str | None = None

    def fits(self, item: Item) -> bool:
        return all(v is None or v == getattr(item, k) for k, v in
                   (("colour", self.colour), ("size", self.size), ("shape", self.shape)))

    def named(self) -> dict[str, str]:
        return {k: v for k, v in (("colour", self.colour), ("size", self.size), ("shape", self.shape)) if v}

    def phrase(self, rng: np.random.Generator) -> str:
        words = [_size_word(self.size, rng)] if self.size else []
        return " ".join(words + ([self.colour] if self.colour else []) + [self.shape or "object"])


# --- relations: (take, a, b, strict) -> whether a stands in the relation to b -------------------------

def left_of(take: Take, a: SeenObject, b: SeenObject, strict: bool) -> bool:
    dx = b.image_x - a.image_x
    return dx >= LR_MARGIN if strict else dx > -LR_SLACK


def right_of(take: Take, a: SeenObject, b: SeenObject, strict: bool) -> bool:
    return left_of(take, b, a, strict)


def touching(take: Take, a: SeenObject, b: SeenObject, strict: bool) -> bool:
    return take.gap(a, b) < (TOUCH_STRICT if strict else TOUCH_LOOSE)


def on_top_of(take: Take, a: SeenObject, b: SeenObject, strict: bool) -> bool:
    return touching(take, a, b, strict) and a.height > b.height and (a.lifted or not strict)


def under(take: Take, a: SeenObject, b: SeenObject, strict: bool) -> bool:
    return on_top_of(take, b, a, strict)


RELATIONS: dict[str, Callable[[Take, SeenObject, SeenObject, bool], bool]] = {
    "left_of": left_of, "right_of": right_of, "on_top_of": on_top_of, "under": under, "touching": touching,
}
# superlative -> (key to minimise, margin over the runner-up)
SUPERLATIVES: dict[str, tuple[Callable[[SeenObject], float], float]] = {
    "nearest": (lambda o: o.camera_distance, NEAR_MARGIN), "farthest": (lambda o: -o.camera_distance, NEAR_MARGIN),
    "leftmost": (lambda o: o.image_x, LR_MARGIN), "rightmost": (lambda o: -o.image_x, LR_MARGIN),
}


# --- choosing expressions -----------------------------------------------------------------------------

def describe(take: Take, rng: np.random.Generator,
             templates_used: Counter) -> list[tuple[str, str, SeenObject, list[int]]]:
    """Up to EXPRESSIONS_PER_IMAGE (sentence_type, sentence, referent, distractor ids), spread over the
    referents of the image and over the templates, balanced by `templates_used` (updated) so rare
    relations get their turn."""
    candidates = [c for target in take.objects if target.referable for c in _candidates(take, target)]
    ranks = rng.permutation(len(candidates))
    per_target: Counter = Counter()
    chosen = []
    remaining = list(range(len(candidates)))
    while remaining and len(chosen) < EXPRESSIONS_PER_IMAGE:
        best = min(remaining, key=lambda i: (per_target[candidates[i][2].instance_id],
                                             templates_used[candidates[i][0]], ranks[i]))
        remaining.remove(best)
        sentence_type, fields, target, description = candidates[best]
        per_target[target.instance_id] += 1
        templates_used[sentence_type] += 1
        words = {key: value.phrase(rng) if isinstance(value, Description) else value for key, value in fields.items()}
        if "size" in words:
            words["size"] = _size_word(words["size"], rng)
        template = PHRASINGS[sentence_type][rng.integers(len(PHRASINGS[sentence_type]))]
        chosen.append((sentence_type, template.format(**words).lower(), target, _distractors(take, target, description)))
    return chosen


def describable(take: Take) -> bool:
    """Whether `take` has EXPRESSIONS_PER_IMAGE distinct expressions to give."""
    return sum(len(_candidates(take, o)) for o in take.objects if o.referable) >= EXPRESSIONS_PER_IMAGE


def _candidates(take: Take, target: SeenObject) -> list[tuple[str, dict, SeenObject, Description]]:
    """Every (sentence_type, template fields, target, what it names of the target) that picks out
    `target` alone in `take` and names nothing of it that another object does not share."""
    item, found = target.item, []
    attribute_templates = {
        "colour_shape": Description(colour=item.colour, shape=item.shape),
        "size_colour_shape": Description(colour=item.colour, size=item.size, shape=item.shape),
        "size_shape": Description(size=item.size, shape=item.shape),
        "colour_object": Description(colour=item.colour),
        "shape": Description(shape=item.shape),
    }
    for sentence_type, description in attribute_templates.items():
        if _matches(take.visible, description) == [target] and _shared(take, target, description):
            fields = {"colour": item.colour, "size": item.size, "shape": item.shape}
            found.append((sentence_type, fields, target, description))

    target_descriptions = [Description(shape=item.shape), Description(colour=item.colour),
                           Description(colour=item.colour, shape=item.shape)]
    for landmark in take.visible:
        landmark_description = _naming(take, landmark) if landmark is not target and landmark.referable else None
        if landmark_description is None:
            continue
        for sentence_type, relation in RELATIONS.items():
            if not relation(take, target, landmark, True):
                continue
            for description in target_descriptions:
                fitting = [o for o in _matches(take.visible, description) if o is not landmark
                           and relation(take, o, landmark, False)]
                if fitting == [target] and _shared(take, target, description):
                    found.append((sentence_type, {"target": description, "landmark": landmark_description}, target,
                                  description))
                    break

    for sentence_type, (key, margin) in SUPERLATIVES.items():
        for description in (Description(), Description(shape=item.shape), Description(colour=item.colour)):
            ranked = sorted(_matches(take.visible, description), key=key)
            if (len(ranked) >= 2 and ranked[0] is target and key(ranked[1]) - key(target) >= margin
                    and _shared(take, target, description)):
                found.append((sentence_type, {"target": description}, target, description))
                break
    return found


def _naming(take: Take, obj: SeenObject) -> Description | None:
    """The most natural description that fits `obj` alone among the visible objects."""
    item = obj.item
    for description in (Description(colour=item.colour, shape=item.shape), Description(shape=item.shape),
                        Description(colour=item.colour, size=item.size, shape=item.shape),
                        Description(colour=item.colour), Description(size=item.size, shape=item.shape)):
        if _matches(take.visible, description) == [obj]:
            return description
    return None


def _shared(take: Take, target: SeenObject, description: Description) -> bool:
    """Each attribute `description` names is also that of some other noticeable visible object."""
    return all(any(getattr(o.item, k) == v for o in take.visible if o is not target and o.noticeable)
               for k, v in description.named().items())


def _distractors(take: Take, target: SeenObject, description: Description) -> list[int]:
    """Instance ids of the other noticeable visible objects sharing an attribute the sentence names."""
    named = description.named()
    return [o.instance_id for o in take.visible if o is not target and o.noticeable
            and any(getattr(o.item, k) == v for k, v in named.items())]


def _matches(objects: list[SeenObject], description: Description) -> list[SeenObject]:
    return [o for o in objects if description.fits(o.item)]


def _size_word(size: str, rng: np.random.Generator) -> str:
    return SIZE_WORDS[size][rng.integers(len(SIZE_WORDS[size]))]
