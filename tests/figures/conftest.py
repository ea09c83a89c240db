"""Shared helpers of the figure tests."""

import pytest

from repro.figures.style import paper_style


@pytest.fixture
def drawn_texts():
    """``drawn_texts(render, df)``: every text and left title a figure's render draws, one string."""

    def texts(render, df) -> str:
        with paper_style() as plt:
            fig = render(df, plt)
            found = [t.get_text() for ax in fig.axes for t in ax.texts] + [ax.get_title(loc="left") for ax in fig.axes]
            plt.close(fig)
        return "\n".join(found)

    return texts
