# Issue 19: each task's answer per criterion (backend/raters/answers.py).

from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('raters', '0003_task_pending_expiry'),
    ]

    operations = [
        migrations.AddField(
            model_name='task',
            name='answer',
            field=models.JSONField(blank=True, null=True),
        ),
    ]
