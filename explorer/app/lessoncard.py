"""The lesson picker and the lesson card (text, "Try this", "Check yourself") of the lesson app.

``lesson_label(lesson)`` is what the picker shows: the lesson's title and whether it is on the
**50-minute lab** path (``core = true`` in its front matter, with its ``minutes``) or optional.
``CardMixin`` (a part of ``views.LessonApp``) fills the card and grades the check questions
(answers computed from the engine, ``checks.py``).
"""
from __future__ import annotations

import html
import logging

import panel as pn

from . import checks as checks_mod
from .controls import md
from .lessons import LessonError, load_lesson

log = logging.getLogger("explorer.app")

#: The lab path's length: the core lessons' minutes add up to at most this.
LAB_MINUTES = 50


def lesson_label(lesson) -> str:
    """'6. Lambert's cosine law — core, 6 min' or '… — optional'."""
    kind = f"core, {lesson.minutes} min" if lesson.core else "optional"
    return f"{lesson.title} — {kind}"


def picker_options(names) -> dict:
    """{label: lesson name} for the lesson picker, in file order (unreadable files by name)."""
    out = {}
    for name in names:
        try:
            out[lesson_label(load_lesson(name))] = name
        except LessonError:
            out[name] = name
    return out


def lab_path(names) -> list:
    """The core lessons (the 50-minute lab), in order: [(name, title, minutes)]."""
    out = []
    for name in names:
        try:
            lesson = load_lesson(name)
        except LessonError:
            continue
        if lesson.core:
            out.append((name, lesson.title, lesson.minutes))
    return out


class CardMixin:
    """The picker and the lesson card of ``views.LessonApp`` (see the module docstring)."""

    def build_picker(self, names):
        path = lab_path(names)
        self.lesson_select = pn.widgets.Select(
            label="Lesson", options=picker_options(names), width=280,
            css_classes=["pe-lesson-select"],
            description=(f"The 50-minute lab: the {len(path)} lessons marked 'core' "
                         f"({sum(m for _, _, m in path)} min); the others are optional."))
        self.lesson_select.param.watch(lambda e: self.open_lesson(e.new), "value")

    def fill_card(self, lesson):
        self.title.object = f"## {html.escape(lesson.title)}"
        self.text.object = lesson.text
        self.prompts.object = "\n".join(f"- {p}" for p in lesson.prompts) or "-"
        self.build_checks()

    def build_checks(self):
        rows = []
        for i, check in enumerate(self.lesson.checks):
            answer = pn.widgets.TextInput(placeholder="e.g. 0.5, 1/2, 50%",
                                          width=150, css_classes=[f"pe-check-input-{i}"])
            button = pn.widgets.Button(label="Check", color="primary", width=70,
                                       css_classes=[f"pe-check-button-{i}"])
            result = pn.pane.HTML("", css_classes=[f"pe-check-result-{i}"],
                                  sizing_mode="stretch_width")

            def on_check(event, i=i, answer=answer, result=result):
                self.check(i, answer.value, result)
            button.on_click(on_check)
            unit = f" ({check.unit.strip()})" if check.unit else ""
            rows.append(pn.Column(md(f"**{i + 1}.** {check.question}{unit}",
                                     sizing_mode="stretch_width"),
                                  pn.Row(answer, button), result,
                                  sizing_mode="stretch_width"))
        self.checks_box.objects = rows or [md("(no check questions)")]

    def check(self, i: int, text: str, result_pane):
        check = self.lesson.checks[i]
        try:
            if i not in self.answers:
                self.answers[i] = checks_mod.compute_answer(self.lesson, check)
            ok, msg = checks_mod.grade(self.answers[i], check, text)
        except Exception as exc:  # a bad probe must not break the page
            log.exception("check failed")
            ok, msg = False, f"The answer could not be computed: {exc}"
        colour = "#1a7f37" if ok else "#b42318"
        result_pane.object = (f"<span class='pe-verdict' data-ok='{int(ok)}' "
                              f"style='color:{colour}'>{html.escape(msg)}</span>")
