# Surface realisation of model captions (issue 18, point 2): a study setting, on by default, and each candidate's
# raw model words beside its realised text.

from django.db import migrations, models


class Migration(migrations.Migration):

    dependencies = [
        ('studies', '0005_duplicate_candidates'),
    ]

    operations = [
        migrations.AddField(
            model_name='candidate',
            name='raw_text',
            field=models.TextField(blank=True),
        ),
        migrations.AddField(
            model_name='study',
            name='realise_model_captions',
            field=models.BooleanField(default=True, help_text='Inflect the built-in models\' captions ("a person walks ... four steps" for the model\'s "a person walk ... four step") so that raters cannot tell them by their grammar; the model\'s own words are kept beside them in the exports and results. Applies to captions generated from now on.'),
        ),
    ]
