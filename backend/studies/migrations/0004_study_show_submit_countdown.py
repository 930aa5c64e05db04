# The per-study option of showing raters when Submit becomes possible (issue 18, point 10). Off by default, so
# existing studies keep the paper's rule: a ranking sooner than min_seconds is stored as rejected_too_fast.

from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('studies', '0003_study_shares'),
    ]

    operations = [
        migrations.AddField(
            model_name='study',
            name='show_submit_countdown',
            field=models.BooleanField(default=False, help_text="Raters see when Submit becomes possible (a countdown to the minimum time) and an earlier submission is refused and kept, not rejected. Off: the paper's silent rule (docs/platform.md)."),
        ),
    ]
