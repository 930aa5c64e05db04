"""Researcher forms: the study settings form and the import upload form."""
import re
import secrets

from django import forms
from django.conf import settings
from django.utils.text import slugify

from backend.studies import protocols
from backend.studies.models import Study

PROLIFIC_COMPLETE_URL = "https://app.prolific.com/submissions/complete?cc={code}"

# Fields shown in groups on the create/edit page, in tab order.
FIELDSETS = [
    ("Basics", ["kind", "title", "slug", "instructions", "consent_text"]),
    ("Protocol", ["protocol", "shown_per_task", "criteria", "adaptive_allocation"]),
    ("Design", ["candidates_per_item", "keep_duplicate_candidates", "realise_model_captions", "ratings_per_item", "items_per_assignment",
                "min_seconds",
                "show_submit_countdown", "require_full_playback", "assignment_timeout_minutes", "seed"]),
    ("Qualification (“master” raters)", ["requires_qualification", "quiz_size", "quiz_pass_fraction",
                                        "qualify_min_approval_rate", "qualify_min_approved_tasks"]),
    ("Attention checks", ["attention_check_rate", "max_failed_checks"]),
    ("Recruitment", ["provider", "invite_token", "completion_code", "code_failed_attention", "code_no_consent",
                     "completion_redirect"]),
]

CODE_RE = re.compile(r"[A-Za-z0-9_-]+")
RESERVED_SLUGS = {"new"}  # /studies/new/ is the create page

# What cannot change once raters may have seen the study (their tasks were built from these).
LOCKED_WHEN_LIVE = ["kind", "slug", "candidates_per_item", "keep_duplicate_candidates", "seed", "protocol",
                    "shown_per_task", "criteria"]
_KEYED_LINE = re.compile(r"([a-z0-9]+(?:[-_][a-z0-9]+)*)\s*:\s*(.+)")


class CriteriaField(forms.CharField):
    """The study's named questions, one per line ("natural: Which motion looks natural?", or just the question,
    whose key is then made from it); adding or removing a line adds or removes a question. Empty: the
    protocol's one question."""

    widget = forms.Textarea

    def prepare_value(self, value):
        if isinstance(value, list):
            return "\n".join(f"{c['key']}: {c['question']}" for c in value)
        return value

    def to_python(self, value):
        if isinstance(value, list):
            return protocols.clean_criteria(value)
        out = []
        for line in (value or "").splitlines():
            line = line.strip()
            if not line:
                continue
            keyed = _KEYED_LINE.fullmatch(line)
            key, question = (keyed.group(1), keyed.group(2)) if keyed else (slugify(line)[:40].strip("-"), line)
            out.append({"key": key, "question": question})
        try:
            return protocols.clean_criteria(out)
        except (TypeError, ValueError) as exc:
            raise forms.ValidationError(str(exc)) from exc


class StudyForm(forms.ModelForm):
    criteria = CriteriaField(
        required=False, label="Questions (per-criterion)",
        help_text="Two or more named questions asked about the same candidates in every task, one per line "
                  "(e.g. “matches-text: Which motion matches the description?” and “natural: Which looks "
                  "natural?”), each answered with the protocol (a ranking, or a choice). Empty: one question.")
    completion_redirect = forms.URLField(
        required=False, assume_scheme="https", max_length=200, label="Completion redirect URL",
        help_text="Where raters go when they finish; {code} is replaced by the outcome's code. "
                  "Prolific default: " + PROLIFIC_COMPLETE_URL)

    class Meta:
        model = Study
        fields = [name for _, names in FIELDSETS for name in names]
        widgets = {
            "kind": forms.RadioSelect,
            "protocol": forms.RadioSelect,
            "criteria": forms.Textarea(attrs={"rows": 3}),
            "provider": forms.RadioSelect,
            "instructions": forms.Textarea(attrs={"rows": 6}),
            "consent_text": forms.Textarea(attrs={"rows": 4}),
            "quiz_pass_fraction": forms.NumberInput(attrs={"step": "0.05", "min": "0", "max": "1"}),
            "qualify_min_approval_rate": forms.NumberInput(attrs={"step": "0.01", "min": "0", "max": "1"}),
            "attention_check_rate": forms.NumberInput(attrs={"step": "0.05", "min": "0", "max": "1"}),
        }
        labels = {
            "consent_text": "Consent text",
            "shown_per_task": "Candidates shown per task (best of N)",
            "adaptive_allocation": "Adaptive allocation: rate first the items whose systems are least settled",
            "min_seconds": "Minimum seconds per item",
            "show_submit_countdown": "Show raters when Submit becomes possible (a countdown to the minimum)",
            "assignment_timeout_minutes": "Assignment timeout (minutes)",
            "quiz_pass_fraction": "Quiz pass fraction",
            "qualify_min_approval_rate": "Or qualified by an approval rate of at least",
            "qualify_min_approved_tasks": "… over at least this many reviewed tasks",
            "max_failed_checks": "Failed checks that end an assignment",
            "keep_duplicate_candidates": "Keep duplicate candidates apart (raters see the same candidate twice)",
            "realise_model_captions": "Realise model captions (inflect the models' lemmas; caption studies)",
            "completion_code": "Completion code: completed",
            "code_failed_attention": "Completion code: failed attention check",
            "code_no_consent": "Completion code: no consent",
        }
        help_texts = {
            "slug": "Part of the rater link /r/<slug>/. Left empty, it is made from the title.",
            "instructions": "Shown to raters before they start, with the platform's rules (minimum time, checks).",
            "candidates_per_item": "How many candidates a rater ranks per item (6 in the TM2T study).",
            "ratings_per_item": "Accepted rankings wanted per item, each from a different rater.",
            "quiz_size": "Gold items in the qualification quiz (their ground truth must be ranked first).",
            "quiz_pass_fraction": "Share of quiz items a rater must get right, 0–1.",
            "qualify_min_approval_rate": "0–1; a rater with this approval record skips the quiz.",
            "attention_check_rate": "Share of tasks that are automatic attention checks, 0–1 (0 = none).",
            "invite_token": "In-house links carry ?invite=<token>. Empty: anyone with the link may take part.",
            "show_submit_countdown": ("Off (the paper's rule): a ranking sent sooner is rejected and the rater is told why on "
                                      "the next page. On: Submit waits for a countdown and an earlier submission is "
                                      "refused, the task kept; the minimum then no longer screens out hasty raters."),
        }

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.fields["slug"].required = False
        self.fields["protocol"].required = False  # a form (or client) that does not name it keeps the study's
        if not self.instance.pk:
            self.initial.setdefault("seed", secrets.randbelow(2**31))
            self.initial.setdefault("invite_token", secrets.token_urlsafe(9))
        else:
            if self.instance.items.exists():
                self._lock("kind", "the items already imported belong to this kind")
            if self.instance.status in (Study.Status.LIVE, Study.Status.CLOSED):
                for name in LOCKED_WHEN_LIVE:
                    self._lock(name, f"the study is {self.instance.get_status_display().lower()}")
        for name, field in self.fields.items():
            if field.help_text:
                field.widget.attrs.setdefault("aria-describedby", f"id_{name}_help")

    def _lock(self, name, why):
        field = self.fields[name]
        field.disabled = True
        field.help_text = f"Locked: {why}."

    @property
    def fieldsets(self):
        for legend, names in FIELDSETS:
            yield legend, [self[name] for name in names]

    def clean_slug(self):
        slug = self.cleaned_data.get("slug") or ""
        if self.fields["slug"].disabled:
            return self.instance.slug
        if not slug:
            slug = slugify(self.data.get("title", ""))[:70] or "study"
            if slug in RESERVED_SLUGS:
                slug = f"{slug}-study"
            base, n = slug, 2
            while Study.objects.filter(slug=slug).exclude(pk=self.instance.pk).exists():
                slug, n = f"{base}-{n}", n + 1
        elif slug in RESERVED_SLUGS:
            raise forms.ValidationError(f"“{slug}” is reserved for the platform's own pages; choose another slug.")
        elif Study.objects.filter(slug=slug).exclude(pk=self.instance.pk).exists():
            raise forms.ValidationError(f"Another study already uses the slug “{slug}”.")
        return slug

    def clean_protocol(self):
        return self.cleaned_data.get("protocol") or self.instance.protocol or Study.Protocol.RANKING

    def clean(self):
        data = super().clean()
        get = data.get
        if get("requires_qualification") and not get("quiz_size"):
            self.add_error("quiz_size", "A study that requires qualification needs a quiz of at least 1 item.")
        if (get("attention_check_rate") or 0) > 0.5:
            self.add_error("attention_check_rate", "At most half of the tasks can be attention checks (0.5).")
        if (get("attention_check_rate") or 0) > 0 and not get("max_failed_checks"):
            self.add_error("max_failed_checks", "With attention checks on, allow at least 1 failed check.")
        self._clean_protocol(data)
        if get("assignment_timeout_minutes") == 0:
            self.add_error("assignment_timeout_minutes", "Give raters at least 1 minute.")
        provider = get("provider")
        codes = {f: (get(f) or "").strip() for f in ("completion_code", "code_failed_attention", "code_no_consent")}
        for f, code in codes.items():
            data[f] = code
            if code and not CODE_RE.fullmatch(code):
                self.add_error(f, "Use letters, digits, '-' and '_' only.")
        if provider == Study.Provider.PROLIFIC:
            outcomes = {"completion_code": "completed work", "code_failed_attention": "a failed attention check",
                        "code_no_consent": "declined consent"}
            for f, outcome in outcomes.items():
                if not codes[f]:
                    self.add_error(f, f"Prolific studies need a completion code for {outcome}.")
            if not get("completion_redirect"):
                data["completion_redirect"] = PROLIFIC_COMPLETE_URL
        used = {}
        for f, code in codes.items():
            if code and code in used:
                self.add_error(f, f"Same code as “{self.fields[used[code]].label}”: each outcome needs its own code.")
            used.setdefault(code, f)
        return data


    def _clean_protocol(self, data):
        protocol, shown, n = data.get("protocol"), data.get("shown_per_task"), data.get("candidates_per_item")
        if shown is not None and protocol != Study.Protocol.BEST_OF_N:
            self.add_error("shown_per_task", "Only best of N shows a chosen number of candidates (ranking shows every "
                                             "candidate, pairwise two): leave this empty.")
        elif shown is not None and n and shown > n:
            self.add_error("shown_per_task", f"Best of N cannot show {shown} candidates when each item has {n} "
                                             f"(candidates per item): choose at most {n}.")


class ImportForm(forms.Form):
    file = forms.FileField(
        label="File to import",
        help_text="Captions or descriptions as .csv/.json, motions as .npy, or a .zip of them.",
        widget=forms.ClearableFileInput(attrs={"accept": ".csv,.json,.npy,.zip", "aria-describedby": "id_file_help"}),
    )

    def clean_file(self):
        f = self.cleaned_data["file"]
        limit = settings.MAX_UPLOAD_BYTES
        if f.size > limit:
            raise forms.ValidationError(
                f"{f.name} is {f.size / 2**20:.1f} MiB; uploads are limited to {limit / 2**20:.1f} MiB "
                "(MAX_UPLOAD_BYTES). Split it into several zips.")
        return f
