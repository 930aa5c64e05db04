# Identical candidates of one item (issue 18, point 1): a candidate can be merged into another of its item,
# which raters see in its place; the study can keep identical candidates apart instead.

import django.db.models.deletion
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('studies', '0004_study_show_submit_countdown'),
    ]

    operations = [
        migrations.AddField(
            model_name='candidate',
            name='merged_into',
            field=models.ForeignKey(blank=True, null=True, on_delete=django.db.models.deletion.SET_NULL, related_name='merged', to='studies.candidate'),
        ),
        migrations.AddField(
            model_name='study',
            name='keep_duplicate_candidates',
            field=models.BooleanField(default=False, help_text='Show identical candidates of an item (the same caption once normalised, the same motion file) separately. Off (recommended): raters see one of them and its rank is credited to every system that produced it.'),
        ),
    ]
