"""The rater pages at /r/<slug>/: instructions and consent, the qualification quiz, tasks one by one,
the completion page, and the researchers' "preview as a rater" (which stores nothing).

The rules live in backend/raters/ (pool, assignments, submission, qualification); these views only translate
between HTTP and them.

One task costs two requests: its page (GET) and the submission (POST), whose answer already names the next
task (the redirect, or `next` in the JSON answer), chosen in the same request. Each request looks the study
up once and the rater's task and assignment together (one query), and hands both down instead of fetching
them again; tests/backend/raters/test_query_counts.py pins the number of queries. Every view here may run
twice (a submission is counted once per task, a task handed out once per rater), so a request whose
database connection dropped is run again (`@idempotent`, backend/dbretry.py).
"""
import math

from django.contrib import messages
from django.http import HttpResponseNotAllowed, JsonResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.views.decorators.http import require_POST

from backend.dbretry import idempotent
from backend.raters import answers, assignments, lookups, pool, providers, qualification, submission
from backend.raters.models import Assignment, Task
from backend.raters.ranking import example
from backend.studies import access, protocols
from backend.studies.access import study_view
from backend.studies.models import Item, Study

NOT_OPEN = {
    Study.Status.CLOSED: ("This study is closed", "Thank you for your interest: this study no longer takes ratings."),
}


def _problem(request, status: int, title: str, message: str, study: Study | None = None):
    if study is not None and study.status not in access.PUBLISHED and not access.can(request.user, study):
        study = None  # an unpublished study's title is for its researchers only (docs/security.md)
    return render(request, "raters/problem.html", {"title": title, "message": message, "study": study}, status=status)


def _study(slug: str) -> Study | None:
    """The study of a rater page; abandoned tasks are expired lazily (at most once per interval)."""
    study = lookups.study(slug)
    if study is not None:
        pool.expire_due(study)
    return study


def _no_study(request):
    return _problem(request, 404, "No such study", "There is no study at this address. Please check the link you were given.")


def _assignment(request, study: Study) -> Assignment | None:
    ident = providers.stored_identity(request, study)
    if ident is None:
        return None
    return lookups.assignment(study, ident.provider, ident.external_id)  # the request's study, not fetched again


def _where_next(assignment: Assignment):
    if assignment.status == Assignment.Status.ACTIVE and assignment.consented_at:
        return redirect("raters:next", slug=assignment.study.slug)
    return redirect("raters:done", slug=assignment.study.slug)


def _next_url(assignment: Assignment, study: Study) -> str:
    """The page after a submission, chosen now: the next task's page, else the completion page."""
    task = assignments.current_task(assignment, study=study)
    if task is None:
        return reverse("raters:done", args=[study.slug])
    return reverse("raters:task", args=[study.slug, task.pk])


def rules(study: Study) -> list[tuple[str, str]]:
    """The rules as the rater reads them before starting (title, sentence)."""
    n = study.candidates_per_item
    things = "descriptions" if study.kind == Study.Kind.CAPTION_RANKING else "motions"
    shown = "motion" if study.kind == Study.Kind.CAPTION_RANKING else "description"
    # An item whose identical candidates were merged shows fewer than n (backend/studies/duplicates.py).
    merged = lookups.has_merged_candidates(study.pk)
    count = f"up to {n} {things}, numbered from 0" if merged else f"{n} {things}, numbered 0–{n - 1}"
    how = (f"For each {shown} you see {count} in a random order. Rank them from the most to the "
           f"least preferred by typing the numbers separated by commas, e.g. {example(n)}. Every number must appear exactly "
           "once; anything else is refused with a message and you can correct it.")
    if answers.is_choice(study):
        how = choice_rule(study, things, shown)
    elif study.criteria:
        crits = answers.criteria(study)
        how += (f" Each task asks {len(crits)} questions about the same {things} ("
                + "; ".join(c.question for c in crits) + "), each with its own ranking; answer every one.")
    out = [
        ("How to answer", how),
        (f"At least {study.min_seconds} seconds per task",
         (f"Answers submitted sooner than {study.min_seconds} seconds after a task first appeared are automatically rejected: "
         "they are not counted, the item goes to another rater, you are told, and you move on to the next task. "
         "Reloading the page does not restart the timer.")
         if not study.show_submit_countdown else
         (f"Submit becomes possible {study.min_seconds} seconds after a task first appears; a countdown next to the "
          "button shows when. An answer sent sooner is not saved and you can send it again. Reloading the page does "
          "not restart the timer.")),
    ]
    if study.require_full_playback:
        out.append(("Play every motion to the end",
                    ("Submit is refused until each motion on the page has been played through at least once; play it and "
                    "submit again.")))
    if study.attention_check_rate > 0:
        wrong = ("a description of a different motion, or one with left and right swapped"
                 if study.kind == Study.Kind.CAPTION_RANKING else "a frozen, backwards or mirrored motion")
        end = ""
        if study.max_failed_checks:
            end = (f" After {study.max_failed_checks} failed check{'s' if study.max_failed_checks != 1 else ''} the study ends"
                   + (" and you receive the failed-attention-check code instead of the completion code"
                      if study.provider == Study.Provider.PROLIFIC else "")
                   + "; your ratings are then not used.")
        out.append(("Attention checks",
                    f"Some tasks contain a deliberately wrong candidate ({wrong}). " + (
                        "Choosing it, or answering that the candidates are "
                        + ("about the same" if study.protocol == Study.Protocol.PAIRWISE else "all good")
                        + ", fails the check" if answers.is_choice(study) else
                        "Ranking it above the correct one fails the check")
                    + ", and you are told when that happens." + end))
    if study.requires_qualification:
        text = ""
        if study.quiz_size and pool.gold_items(study).exists():
            q = min(study.quiz_size, pool.gold_items(study).count())
            need = qualification.quiz_required_correct(q, study.quiz_pass_fraction)
            ref = "the description a person wrote for the motion" if study.kind == Study.Kind.CAPTION_RANKING else "the recorded motion"
            first = "choosing the reference" if answers.is_choice(study) else "ranking the reference first"
            text = (f"First, {q} qualification question{'s' if q != 1 else ''}: one candidate is the reference ({ref}). You pass "
                    f"by {first} in at least {need} of {q}. The quiz is untimed and you have one attempt; "
                    "if you do not pass, you will be asked to return the study, which does not count against you. ")
        text += (f"Raters with at least {study.qualify_min_approval_rate:.0%} of their reviewed work approved, over at least "
                 f"{study.qualify_min_approved_tasks} tasks, qualify without the quiz.")
        out.append(("Qualification", text))
    out.append(("Time limit",
                (f"Each task must be submitted within {study.assignment_timeout_minutes} minutes of being given to you; after "
                "that it goes to another rater and you get a new one.")))
    out.append(("Review",
                "Researchers review the work. Work that ignores these rules may be returned or rejected, always with a reason."))
    return out


def choice_rule(study: Study, things: str, shown: str) -> str:
    """The "How to answer" rule of a choice protocol (pairwise, best of N), per-criterion studies included."""
    crits = answers.criteria(study)
    if study.protocol == Study.Protocol.PAIRWISE:
        text = (f"For each {shown} you see two {things}, A and B, side by side in a random order. Choose the one you "
                "prefer; choose “About the same” when neither is better, or “Both bad” when neither is acceptable.")
    else:
        m = study.shown_per_task or protocols.BEST_OF_N_MAX
        text = (f"For each {shown} you see up to {m} {things} side by side (A, B, …) in a random order. Choose the "
                "best; choose “All good” when every one is acceptable and none stands out, or “All bad” when none is.")
    if len(crits) > 1:
        text += (f" Each task asks {len(crits)} questions about the same {things} (" + "; ".join(c.question for c in crits)
                 + "); answer every one before submitting.")
    return text + " You can choose with the mouse, by touch, or with the keys A–D (or 1–4) inside a question."


@idempotent
def start(request, slug):
    study = _study(slug)
    if study is None:
        return _no_study(request)
    context = {"study": study, "rules": rules(study)}
    if request.GET.get("preview"):  # researchers who may view the study (backend/studies/access.py)
        return access.refusal(request, study, access.VIEW) or render(request, "raters/start.html",
                                                                      {**context, "preview": True})
    try:
        ident = providers.identify(request, study)
    except providers.ProviderError as exc:
        return _problem(request, exc.status, "Cannot start this study", exc.message, study)
    if ident.preview and study.status in access.PUBLISHED:  # MTurk's preview of a HIT: the instructions only
        return render(request, "raters/start.html", {**context, "mturk_preview": True})
    assignment = _assignment(request, study)
    if assignment is not None:
        return _where_next(assignment)
    if study.status != Study.Status.LIVE:
        title, message = NOT_OPEN.get(study.status, ("This study is not open yet", "Please come back when it has been published."))
        return _problem(request, 403, title, message, study)
    if not pool.has_open_items(study):
        return _problem(request, 200, "All places are taken",
                        "Every item in this study already has its ratings. Thank you; please return the study on your platform.", study)
    return render(request, "raters/start.html", context)


@idempotent
@require_POST
def consent(request, slug):
    study = _study(slug)
    if study is None:
        return _no_study(request)
    ident = providers.stored_identity(request, study)
    if ident is None:
        return _problem(request, 403, "Your session has ended",
                        "Please open the study link again (your browser must accept cookies from this site).", study)
    existing = _assignment(request, study)
    if existing is not None:
        return _where_next(existing)
    if study.status != Study.Status.LIVE:
        return _problem(request, 403, "This study is not open", "It cannot be started now.", study)
    choice = request.POST.get("consent")
    if choice not in {"agree", "decline"}:
        return _problem(request, 400, "Please choose", "Choose whether you agree to take part.", study)
    return _where_next(assignments.start_assignment(study, ident, consent=choice == "agree"))


@idempotent
def next_task(request, slug):
    study = _study(slug)
    if study is None:
        return _no_study(request)
    assignment = _assignment(request, study)
    if assignment is None:
        return redirect("raters:start", slug=slug)
    task = assignments.current_task(assignment, study=study)
    if task is None:
        return redirect("raters:done", slug=slug)
    return redirect("raters:task", slug=slug, task_id=task.pk)


def _task_page(request, study, task, *, progress, problems=(), data=None, status=200, preview=None):
    """The task page; `data`: the refused submission's form, whose values the page shows again."""
    candidates = lookups.candidates_in_order(task)
    n = len(candidates)
    wait = submission.seconds_until_submit(task, study)  # None: no countdown (the paper's rule)
    values = answers.entered(study, data or {})
    context = {
        "study": study, "task": task, "item": task.item, "candidates": candidates, "n": n, "last": n - 1,
        "example": example(n), "progress": progress, "problems": problems, "value": values.get("ranking", ""),
        "preview": preview,
        "submit_wait": None if wait is None else {"ms": round(wait * 1000), "s": math.ceil(wait)},
        "is_caption_ranking": study.kind == Study.Kind.CAPTION_RANKING,
        "percent": round(100 * (progress["current"] - 1) / progress["total"]) if progress["total"] else 0,
    }
    if not answers.is_choice(study):
        if study.criteria:  # one ranking per named question
            context["ranking_blocks"] = [{"key": c.key, "question": c.question, "field": answers.field_name(study, c.key),
                                          "value": values.get(answers.field_name(study, c.key), "")}
                                         for c in answers.criteria(study)]
        return render(request, "raters/task.html", context, status=status)
    context["questions"] = choice_questions(study, candidates, values)
    context["shown"] = [{"candidate": c, "label": answers.label(k)} for k, c in enumerate(candidates)]
    return render(request, "raters/choice_task.html", context, status=status)


def default_question(study: Study) -> str:
    """The question of a choice study without named criteria."""
    pair = study.protocol == Study.Protocol.PAIRWISE
    if study.kind == Study.Kind.CAPTION_RANKING:
        return f"Which description matches the motion {'better' if pair else 'best'}?"
    return f"Which motion matches the description {'better' if pair else 'best'}?"


def choice_questions(study: Study, candidates, values: dict) -> list[dict]:
    """One block per criterion for raters/choice_task.html: its question, field, the shown candidates as
    options (label A–D, and the caption in a caption study) and the protocol's verdicts."""
    caption = study.kind == Study.Kind.CAPTION_RANKING
    out = []
    for n, c in enumerate(answers.criteria(study)):
        field = answers.field_name(study, c.key)
        picks = [{"value": str(k), "label": answers.label(k), "text": cand.text if caption else f"Motion {answers.label(k)}"}
                 for k, cand in enumerate(candidates)]
        verdicts = [{"value": v, "text": words} for v, words in answers.VERDICTS[study.protocol].items()]
        out.append({"n": n, "key": c.key, "field": field, "question": c.question or default_question(study),
                    "value": values.get(field, ""), "picks": picks, "verdicts": verdicts})
    return out


@idempotent
def task(request, slug, task_id):
    if request.method not in {"GET", "POST"}:
        return HttpResponseNotAllowed(["GET", "POST"])
    task = _my_task(request, slug, task_id)
    if task is None:
        study = _study(slug)
        if study is None:
            return _no_study(request)
        if not Task.objects.filter(pk=task_id, assignment__study=study).exists():
            return _problem(request, 404, "No such task",
                            f"There is no task {task_id} in this study; nothing was stored. Use the study link to continue.",
                            study)
        return _problem(request, 403, "This task is not yours",
                        "This task belongs to another rater, so it cannot be shown or answered here; nothing was stored. "
                        "Use the study link to continue with your own tasks.", study)
    mine = task.assignment
    study = mine.study
    if task.status != Task.Status.PENDING or mine.status != Assignment.Status.ACTIVE:
        expired = task.status == Task.Status.ABANDONED and mine.status == Assignment.Status.ACTIVE
        message = "That task had expired and went to another rater; here is a new one." if expired else ""
        if request.method == "POST":  # e.g. the same answer posted twice: counted once
            if getattr(request, "db_retried", False) and not expired:  # this request's first run stored it
                outcome = submission.stored_outcome(task)
            else:
                outcome = submission.Outcome("expired" if expired else "duplicate", message=message)
            return _after_submission(request, study, mine, outcome)
        if message and _shows_messages(request):
            messages.warning(request, message)
        return _where_next(mine)

    if request.method == "POST":
        outcome = submission.submit(task, request.POST, request.POST.get("events"))
        if outcome.kind in REFUSED:
            task.refresh_from_db(fields=["first_served_at"])  # the page's countdown
            page = _task_page(request, study, task, progress=assignments.progress(task), problems=outcome.problems,
                              data=request.POST, status=400)
            return _outcome_response(request, slug, outcome, page)
        return _after_submission(request, study, mine, outcome)

    assignments.serve(task)
    return _task_page(request, study, task, progress=assignments.progress(task))


def _my_task(request, slug: str, task_id: int) -> Task | None:
    """The task, with its assignment, rater and study, when it belongs to this browser's rater: one query, the
    study's lookup included (and its expiry run, as _study does)."""
    task = lookups.task_with_study(task_id, slug)
    if task is None:
        return None
    ident = providers.stored_identity(request, task.assignment.study)
    rater = task.assignment.rater
    if ident is None or (rater.provider, rater.external_id) != (ident.provider, ident.external_id):
        return None
    if pool.expire_due(task.assignment.study):  # it may just have expired this task
        task.refresh_from_db(fields=["status"])
    return task


def _after_submission(request, study: Study, assignment: Assignment, outcome):
    """The answer to a submission that was not refused: the next task's page, chosen in this request."""
    if outcome.message and _shows_messages(request):
        messages.warning(request, outcome.message)
    assignment.study = study
    where = _next_url(assignment, study)
    return _outcome_response(request, study.slug, outcome, redirect(where), where)


# A script or API client cannot read a refusal from a 302: every answer to a POST says what happened in
# X-Submission-Outcome, and a client asking for JSON (Accept: application/json) gets that as the status.
OUTCOME_STATUS = {"accepted": 200, "quiz": 200, "failed_check": 200, "duplicate": 200, "too_fast": 422,
                  "invalid": 400, "playback": 400, "wait": 400, "expired": 410}
# Refusals: nothing stored, the task page comes back with the problems (the rater corrects and resubmits).
REFUSED = {"invalid", "playback", "wait"}


def _wants_json(request) -> bool:
    accept = request.headers.get("Accept", "")
    return "application/json" in accept and "text/html" not in accept


def _shows_messages(request) -> bool:
    """Whether the next page the browser shows should carry the outcome's message: every HTML answer, and the
    ranking widget's JSON one (it sends X-Ranking-Widget and then opens `next` itself)."""
    return not _wants_json(request) or request.headers.get("X-Ranking-Widget") == "1"


def _outcome_response(request, slug, outcome, browser_response, where: str | None = None):
    """`where`: the page to open next (the next task's, or the completion page); /next/ after a refusal."""
    if _wants_json(request):
        body = {"outcome": outcome.kind, "stored": outcome.stored, "counted": outcome.kind == "accepted",
                "message": outcome.message, "problems": outcome.problems,
                "next": where or reverse("raters:next", args=[slug])}
        if outcome.wait_seconds is not None:  # "wait": how long until the submission counts
            body["wait_seconds"] = round(outcome.wait_seconds, 3)
        response = JsonResponse(body, status=OUTCOME_STATUS[outcome.kind])
    else:
        response = browser_response
    response["X-Submission-Outcome"] = outcome.kind
    return response


@idempotent
def done(request, slug):
    study = _study(slug)
    if study is None:
        return _no_study(request)
    if request.GET.get("preview") and access.can(request.user, study, access.VIEW):
        return render(request, "raters/done.html", {"study": study, "preview": True})
    assignment = _assignment(request, study)
    if assignment is None:
        return redirect("raters:start", slug=slug)
    if assignment.status == Assignment.Status.ACTIVE and assignment.consented_at:
        return redirect("raters:next", slug=slug)
    tally = lookups.status_counts(assignment.pk)  # one query for every status
    counts = {s: tally.get(s, 0) for s in Task.Status.values}
    context = {"study": study, "assignment": assignment, "completion": providers.completion(study, assignment),
               "counts": counts, "Status": Assignment.Status}
    if assignment.status == Assignment.Status.NOT_QUALIFIED:
        correct, total = qualification.quiz_score(assignment)
        context["quiz"] = {"correct": correct, "total": total,
                           "needed": qualification.quiz_required_correct(total, study.quiz_pass_fraction)}
    return render(request, "raters/done.html", context)


# ---------------------------------------------------------------- preview as a rater (viewers or better, stores nothing)

def preview_sequence(study: Study) -> list[tuple[Item, str, str]]:
    """What a rater would meet, as (item, purpose, note for the researcher)."""
    seq = []
    if study.requires_qualification and study.quiz_size:
        seq += [(g, Task.Purpose.QUIZ, "qualification question (gold item)") for g in pool.gold_items(study)[: study.quiz_size]]
    regular = [(i, Task.Purpose.RATING, "regular item") for i in pool.regular_items(study)[: study.items_per_assignment]]
    check = pool.check_items(study).first()
    if check is not None:
        regular.insert(min(1, len(regular)), (check, Task.Purpose.ATTENTION, f"attention check: {check.get_check_kind_display()}"))
    return seq + regular


@study_view(access.VIEW)
def preview_task(request, study, n):
    """What a rater would see, for researchers who may view the study (items, candidates, gold items, checks)."""
    slug = study.slug
    seq = preview_sequence(study)
    if not seq:
        return _problem(request, 200, "Nothing to preview", "This study has no items yet.", study)
    if n >= len(seq):
        return redirect(reverse("raters:done", args=[slug]) + "?preview=1")
    item, purpose, note = seq[n]
    fake = Task(item=item, purpose=purpose, position=n, shown_order=pool.preview_order(study, item, purpose))
    progress = {"label": "Preview: task", "current": n + 1, "total": len(seq)}
    preview = {"note": note, "next": reverse("raters:preview_task", args=[slug, n + 1])}
    if request.method == "POST":
        try:
            fake.answer = answers.parse_answer(study, request.POST, len(fake.shown_order))
        except answers.AnswerError as exc:
            return _task_page(request, study, fake, progress=progress, problems=exc.problems, preview=preview,
                              data=request.POST, status=400)
        if answers.is_choice(study):
            said = "; ".join(f"{q} {w}" if q else w for q, w in answers.in_words(study, fake))
            messages.info(request, f"Preview: “{said}” is a valid answer. Nothing was stored; a rater would be rejected "
                                   f"if they submitted within {study.min_seconds} s.")
        else:
            ranking = fake.answer[answers.first_key(study)]
            messages.info(request, f"Preview: {','.join(map(str, ranking))} is a valid ranking. Nothing was stored; a "
                                   f"rater would be rejected if they submitted within {study.min_seconds} s.")
        return redirect(preview["next"])
    return _task_page(request, study, fake, progress=progress, preview=preview)
