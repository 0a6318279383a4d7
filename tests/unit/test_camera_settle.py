"""The camera's decision after a trigger that brought no confirmation (link/camera.py
``next_step``), with the cases of the double-photo race worked through: no subprocess."""

from __future__ import annotations

import pytest

from link.camera import Next, Settled, next_step


def test_the_race_a_resent_trigger_took_the_image_whose_confirmation_was_lost():
    """docs/reliability.md: the shot of sequence n failed and was reported; a resend of n
    (its ack lost) then took image 7, whose confirmation was lost. Before the capture
    began the camera held 7 images (indices 0..6), after the trigger settled 8: image 7
    is this capture's, and no new number may be triggered (it would take image 8)."""
    assert next_step(Settled(failure_reported=True, count_before=7, count_after=8)) is Next.TAKEN


def test_a_failure_with_nothing_taken_gets_a_new_number():
    """The shot failed, the count did not move: nothing can turn up any more, so the next
    trigger is a new image under a new number."""
    assert next_step(Settled(True, 7, 7)) is Next.NEW_NUMBER


def test_no_answer_and_nothing_taken_keeps_the_number():
    """No failure report, count unchanged: the trigger never reached the camera (or its
    shot is not known failed); the same number again cannot double anything."""
    assert next_step(Settled(False, 7, 7)) is Next.SAME_NUMBER


def test_a_lost_confirmation_is_found_by_the_count():
    assert next_step(Settled(False, 0, 1)) is Next.TAKEN


@pytest.mark.parametrize("before,after", [(None, 8), (7, None), (None, None)])
@pytest.mark.parametrize("failed", [True, False])
def test_a_camera_that_cannot_count_keeps_the_number(before, after, failed):
    """PX4's camera trigger answers no CAMERA_CAPTURE_STATUS (and a count may be lost):
    without both counts a reported failure cannot be told from a failure followed by a
    resend's unconfirmed image, so the number stays (a spec camera never takes a second
    image under one number)."""
    settled = Settled(failed, before, after)
    assert not settled.counted
    assert next_step(settled) is Next.SAME_NUMBER


def test_two_images_for_one_capture_are_still_taken_not_retaken():
    """A camera that somehow shot twice (count + 2): the capture is taken; a retrigger
    would make it three."""
    assert next_step(Settled(True, 3, 5)) is Next.TAKEN
