// Accounts: one's own password (a dialog from the top bar) and, for operators, the list
// of users with Disable / Enable and Make operator / member.

import { api } from "./api.js";
import { submitting } from "./forms.js";
import { h, roomLabel } from "./util.js";

/** Set up accounts on `page`. Returns `refreshUsers()` (operators' list; a no-op for members). */
export function setupAccount(page) {
  const { $, state } = page;
  const dialog = $("password-dialog");
  const form = $("password-form");

  $("password-open").addEventListener("click", () => {
    form.reset();
    for (const el of form.querySelectorAll("[data-error-for]")) el.textContent = "";
    dialog.showModal();
    form.current.focus();
  });
  $("password-cancel").addEventListener("click", () => dialog.close());
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    submitting(form, async () => {
      await api.changePassword(form.current.value, form.new.value);
      dialog.close();
      form.reset();
      page.log("notice", "password changed", "your other sessions were signed out");
    });
  });

  async function refreshUsers() {
    if (state.me?.role !== "operator") return;
    try {
      const answer = await api.users();
      $("users-rows").replaceChildren(...answer.data.map(row));
    } catch (err) {
      $("users-error").textContent = err.message;
    }
  }

  async function change(user, body) {
    $("users-error").textContent = "";
    try {
      await api.updateUser(user.username, body);
    } catch (err) {
      $("users-error").textContent = `${user.username}: ${err.message}`;
    }
    await refreshUsers();
  }

  function row(u) {
    const self = u.username === state.me?.username;
    const other = u.role === "operator" ? "member" : "operator";
    return h(
      "tr",
      { dataset: { user: u.username, active: String(u.active) } },
      h("td", {}, u.username, self ? h("span", { class: "muted" }, " (you)") : null),
      h("td", {}, u.role),
      h("td", {}, u.home_room ? roomLabel(u.home_room) : "—"),
      h("td", {}, h("span", { class: `badge ${u.active ? "st-done" : "st-cancelled"}` }, u.active ? "active" : "disabled")),
      h(
        "td",
        { class: "user-actions" },
        h(
          "button",
          { type: "button", class: `btn btn-small ${u.active ? "btn-danger" : ""}`, disabled: self, onclick: () => change(u, { active: !u.active }) },
          u.active ? "Disable" : "Enable",
        ),
        h("button", { type: "button", class: "btn btn-small", disabled: self, onclick: () => change(u, { role: other }) }, `Make ${other}`),
      ),
    );
  }

  return { refreshUsers };
}
