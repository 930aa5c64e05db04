"""Recruitment providers: who a rater is, and where they go when they are done.

in-house   a link to /r/<slug>/, with ?invite=<token> when the study has an invite token; the rater is an
           anonymous id kept in the browser session (one per browser, shared across studies).
Prolific   /r/<slug>/?PROLIFIC_PID=…&STUDY_ID=…&SESSION_ID=…; completion codes per outcome (completed,
           failed attention check, no consent) and the completion redirect
           https://app.prolific.com/submissions/complete?cc=<code> (or study.completion_redirect, where
           "{code}" is replaced by the code).
MTurk      legacy parameters workerId, assignmentId, hitId (and turkSubmitTo) for existing installations;
           assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE is MTurk's preview: instructions only, nothing stored.

Only the start page reads these parameters; afterwards the identity lives in the session.
"""
import re
import secrets
from dataclasses import dataclass, field
from urllib.parse import quote, urlsplit

from backend.studies.models import Study

SESSION_KEY = "motioneval.raters"  # {study slug: identity}
ANON_KEY = "motioneval.anon_id"
PROLIFIC_COMPLETE = "https://app.prolific.com/submissions/complete?cc="
MTURK_PREVIEW = "ASSIGNMENT_ID_NOT_AVAILABLE"
MTURK_SUBMIT_HOSTS = {"www.mturk.com", "workersandbox.mturk.com"}
_ID = re.compile(r"[A-Za-z0-9_\-]{1,100}", re.ASCII)


class ProviderError(Exception):
    """Why a visitor cannot start, as a sentence for them, with the HTTP status to answer."""

    def __init__(self, message: str, status: int = 400):
        self.message, self.status = message, status
        super().__init__(message)


@dataclass
class Identity:
    provider: str
    external_id: str
    params: dict = field(default_factory=dict)
    preview: bool = False


@dataclass
class Completion:
    code: str = ""
    redirect_url: str = ""
    post_url: str = ""  # MTurk ExternalQuestion: the form posts back to turkSubmitTo
    post_fields: dict = field(default_factory=dict)


def _valid_id(value: str, name: str) -> str:
    if not _ID.fullmatch(value):
        raise ProviderError(f"The {name} in the link is not valid (letters, digits, '-' and '_' only, at most 100).")
    return value


class InHouse:
    key = Study.Provider.INHOUSE

    def identify(self, request, study, stored):
        token = request.GET.get("invite")
        if study.invite_token:
            # compare_digest takes ASCII text only; any other token is wrong anyway (found by the fuzzer).
            if token is not None and not (token.isascii() and secrets.compare_digest(token, study.invite_token)):
                raise ProviderError("This invitation link is not valid for this study. Please check the link you were sent.", 403)
            if token is None and not stored:
                raise ProviderError("This study is by invitation: please open the link you were sent (it carries ?invite=…).", 403)
        if stored:
            return Identity(**stored)
        anon = request.session.get(ANON_KEY)
        if not anon:
            anon = request.session[ANON_KEY] = "anon-" + secrets.token_hex(10)
        return Identity(self.key, anon)

    def completion(self, study, assignment):
        code = assignment.completion_code
        return Completion(code=code, redirect_url=_redirect(study.completion_redirect, code))


class Prolific:
    key = Study.Provider.PROLIFIC

    def identify(self, request, study, stored):
        pid = request.GET.get("PROLIFIC_PID")
        if pid:
            params = {k: _valid_id(request.GET[k], k) for k in ("STUDY_ID", "SESSION_ID") if request.GET.get(k)}
            return Identity(self.key, _valid_id(pid, "PROLIFIC_PID"), params)
        if stored:
            return Identity(**stored)
        raise ProviderError("This study runs on Prolific: please open it from your Prolific dashboard "
                            "(the link carries your PROLIFIC_PID).", 403)

    def completion(self, study, assignment):
        code = assignment.completion_code
        if not code:
            return Completion()
        return Completion(code=code, redirect_url=_redirect(study.completion_redirect, code) or PROLIFIC_COMPLETE + quote(code))


class MTurkLegacy:
    key = Study.Provider.MTURK_LEGACY

    def identify(self, request, study, stored):
        assignment_id = request.GET.get("assignmentId")
        if assignment_id == MTURK_PREVIEW:
            return Identity(self.key, "", {"assignmentId": MTURK_PREVIEW}, preview=True)
        worker = request.GET.get("workerId")
        if worker:
            params = {k: _valid_id(request.GET[k], k) for k in ("assignmentId", "hitId") if request.GET.get(k)}
            submit_to = request.GET.get("turkSubmitTo", "")
            if submit_to:
                parts = urlsplit(submit_to)
                if parts.scheme != "https" or parts.hostname not in MTURK_SUBMIT_HOSTS:
                    raise ProviderError("turkSubmitTo must be https://www.mturk.com or https://workersandbox.mturk.com.")
                params["turkSubmitTo"] = f"https://{parts.hostname}"
            return Identity(self.key, _valid_id(worker, "workerId"), params)
        if stored:
            return Identity(**stored)
        raise ProviderError("This task expects MTurk-style parameters (workerId, assignmentId, hitId) in the link.", 403)

    def completion(self, study, assignment):
        done = Completion(code=assignment.completion_code, redirect_url=_redirect(study.completion_redirect, assignment.completion_code))
        submit_to = assignment.external.get("turkSubmitTo")
        if submit_to and assignment.external.get("assignmentId") and done.code:
            done.post_url = f"{submit_to}/mturk/externalSubmit"
            done.post_fields = {"assignmentId": assignment.external["assignmentId"], "completion_code": done.code}
        return done


PROVIDERS = {p.key: p for p in (InHouse(), Prolific(), MTurkLegacy())}


def _redirect(template: str, code: str) -> str:
    if not template or not code:
        return ""
    return template.replace("{code}", quote(code)) if "{code}" in template else template


def provider_for(study: Study):
    return PROVIDERS.get(study.provider, PROVIDERS[Study.Provider.INHOUSE])


def identify(request, study: Study) -> Identity:
    """The start page: read the provider's parameters (or the session) and remember who this is."""
    stored = stored_identity(request, study)
    ident = provider_for(study).identify(request, study, stored.__dict__ if stored else None)
    if not ident.preview:
        all_ids = dict(request.session.get(SESSION_KEY, {}))
        all_ids[study.slug] = {"provider": ident.provider, "external_id": ident.external_id, "params": ident.params}
        request.session[SESSION_KEY] = all_ids
    return ident


def stored_identity(request, study: Study) -> Identity | None:
    """Every page after the start page: the identity the start page stored, if any."""
    data = request.session.get(SESSION_KEY, {}).get(study.slug)
    if not data or data.get("provider") != study.provider:
        return None
    return Identity(data["provider"], data["external_id"], data.get("params", {}))


def completion_code(study: Study, outcome: str) -> str:
    """The code a rater gets for an assignment outcome (Assignment.Status value).

    Prolific needs the study's codes (prepare_launch insists on them); elsewhere a study without a
    completion code gives each finished assignment its own random code, which the researcher can match.
    """
    from backend.raters.models import Assignment

    if outcome == Assignment.Status.COMPLETED:
        return study.completion_code or ("" if study.provider == Study.Provider.PROLIFIC else secrets.token_hex(4).upper())
    if outcome == Assignment.Status.FAILED_ATTENTION:
        return study.code_failed_attention
    if outcome == Assignment.Status.NO_CONSENT:
        return study.code_no_consent
    return ""


def completion(study: Study, assignment) -> Completion:
    return provider_for(study).completion(study, assignment)
