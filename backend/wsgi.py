import os

from django.core.wsgi import get_wsgi_application

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "backend.settings")
application = get_wsgi_application()

# Import every view now, as the process starts, not on its first request: the results pages bring in the analysis
# and matplotlib (about 1.4 s on a 2-core box), which the first researcher to open a results page would otherwise wait for.
from django.urls import get_resolver

_ = get_resolver().url_patterns
