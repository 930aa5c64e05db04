# Issue 19: study protocols (ranking, pairwise, best of N), per-criterion questions, protocol twins, adaptive allocation.

import django.core.validators
import django.db.models.deletion
from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('studies', '0006_realised_captions'),
    ]

    operations = [
        migrations.AddField(
            model_name='study',
            name='adaptive_allocation',
            field=models.BooleanField(default=False, help_text='Give the next tasks to the items whose comparisons are least settled (issue 20).'),
        ),
        migrations.AddField(
            model_name='study',
            name='compare_with',
            field=models.ForeignKey(blank=True, null=True, on_delete=django.db.models.deletion.SET_NULL, related_name='compared_by', to='studies.study'),
        ),
        migrations.AddField(
            model_name='study',
            name='criteria',
            field=models.JSONField(blank=True, default=list),
        ),
        migrations.AddField(
            model_name='study',
            name='protocol',
            field=models.CharField(choices=[('ranking', 'Ranking (every candidate, most to least preferred)'), ('pairwise', 'Pairwise (A or B, about the same, both bad)'), ('best_of_n', 'Best of N (choose one of 2–4, all good, all bad)')], default='ranking', max_length=20),
        ),
        migrations.AddField(
            model_name='study',
            name='shown_per_task',
            field=models.PositiveSmallIntegerField(blank=True, help_text='Best of N: candidates shown side by side per task, 2–4 (empty: 4, or fewer when an item has fewer). Ranking shows every candidate; pairwise always shows 2.', null=True, validators=[django.core.validators.MinValueValidator(2), django.core.validators.MaxValueValidator(4)]),
        ),
    ]
